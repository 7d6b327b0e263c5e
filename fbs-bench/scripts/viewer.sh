#!/usr/bin/env bash
# Presented frames per second of `fbs view` while orbiting, and the delay to the
# full-resolution frame once the camera stops, measured with the viewer's script mode under
# Xvfb (docs/viewer.md, "Scripts").
#
#   fbs-bench/scripts/viewer.sh [FBS] [BACKEND] [SIZE] [SCENE...]
#
# BACKEND is cpu, wgpu or vulkan. Defaults: target/release/fbs, cpu, 1024x768, bumps-64 and
# every example. Prints the load average first, then one line per scene: presented frames per
# second over the orbit, the frame size on screen at the orbit's end, refine_ms (last drag to
# the full-resolution frame), full_ms (that frame's render time) and present (how frames
# reached the window: device, copied or uploaded; docs/viewer.md).
set -euo pipefail
cd "$(dirname "$0")/../.."
fbs=${1:-target/release/fbs}
backend=${2:-cpu}
size=${3:-1024x768}
shift $(( $# < 3 ? $# : 3 ))
scenes=("$@")
[ ${#scenes[@]} -gt 0 ] || scenes=(bumps-64 examples/*.toml)
export NODEVICE_SELECT=1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
{
  echo "wait 3"
  echo "status $work/a.json"
  for _ in $(seq 150); do echo "drag 6 0"; echo "wait 1"; done
  echo "status $work/b.json"
  echo "screenshot $work/full.png"
  echo "status $work/c.json"
  echo "quit"
} > "$work/orbit.txt"
echo "# $("$fbs" --version 2>/dev/null || echo fbs), backend $backend, $size, $(date -u '+%F %H:%M UTC'), load average $(cut -d' ' -f1-3 /proc/loadavg)"
printf '%-28s %8s %10s %12s %10s %9s\n' scene fps moving_res refine_ms full_ms present
for s in "${scenes[@]}"; do
  xvfb-run -a -s "-screen 0 1280x1024x24" "$fbs" view "$s" --backend "$backend" --size "$size" \
    --script "$work/orbit.txt" > /dev/null
  python3 - "$s" "$work" <<'PY'
import json, sys
s, w = sys.argv[1], sys.argv[2]
a, b, c = (json.load(open(f"{w}/{n}.json")) for n in "abc")
fps = (b["frames_presented"] - a["frames_presented"]) / (b["elapsed_s"] - a["elapsed_s"])
res = "x".join(map(str, b["resolution"]))
refine = "playing" if c["playing"] else f"{c['refine_ms']:.0f}"
print(f"{s:<28} {fps:8.1f} {res:>10} {refine:>12} {c['frame_ms']:10.0f} {c.get('present') or '-':>9}")
PY
done
echo "# load average at the end $(cut -d' ' -f1-3 /proc/loadavg)"
