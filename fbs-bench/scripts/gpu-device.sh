#!/bin/bash
# One run on a machine with a GPU, in about ten minutes: builds fbs and fbs-bench, runs the GPU
# backends' conformance suites, `fbs-bench paper` and `fbs-bench scaling --backends
# cpu,wgpu,vulkan` at 1920x1080, and `fbs render --stats` of a few scenes on each GPU backend
# (per-pass GPU times, with and without depth and normals read back), all into one folder.
# Prints the card's name first and the folder last. A step that fails is recorded in
# summary.txt and the run goes on; the exit status is 1 if any step failed.
#
#   usage: gpu-device.sh [--quick] [--profile NAME] [--out DIR]
#     --quick         256x144, few counts and frames, a subset of the conformance tests (to
#                     check the script itself, e.g. on lavapipe)
#     --profile NAME  cargo profile of the build and the tests (default: release; `ci` is the
#                     release code generation without LTO, and reuses a build made for the tests)
#     --out DIR       output folder (default: results/gpu-device-<date>-<host>)
#
# Output: summary.txt (card, commands, exit codes, seconds), backends.txt (`fbs backends`),
# tests-<backend>.log, paper/ and scaling/ (the studies' CSV files, READMEs and charts),
# stats/<backend>-<scene>[-geometry].json (`fbs render --stats`: frame, GPU and per-pass GPU
# times) and passes.csv (those times in one table).
set -uo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"

quick=0
profile=release
out=""
while [ $# -gt 0 ]; do
  case $1 in
    --quick) quick=1 ;;
    --profile) profile=${2:?--profile needs a name}; shift ;;
    --out) out=${2:?--out needs a folder}; shift ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "gpu-device.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
[ -n "$out" ] || out="results/gpu-device-$(date -u +%Y-%m-%d)-$(hostname -s 2>/dev/null || uname -n)"
mkdir -p "$out/stats" || exit 2
out=$(cd "$out" && pwd)
export NODEVICE_SELECT=1 CARGO_TERM_COLOR=never

if [ $quick = 1 ]; then
  size=256x144
  paper_args=(--counts 0,16,256 --frames 2 --warmup 1)
  scaling_args=(--paper 0,256 --bumps 0,16 --frames 1)
  tests=(gpu_ sphere paper_256)
  repeat=2
else
  size=1920x1080
  paper_args=()
  scaling_args=()
  tests=()
  repeat=10
fi

rc=0
summary="$out/summary.txt"
: > "$summary"
note() { echo "$*" | tee -a "$summary"; }
# step NAME TIMEOUT_S CMD...: run CMD (output to NAME.log), record its exit status and time.
step() {
  local name=$1 limit=$2; shift 2
  local t0=$SECONDS
  timeout "$limit" "$@" > "$out/$name.log" 2>&1
  local r=$?
  note "$name: exit $r, $((SECONDS - t0)) s: $*"
  [ $r = 0 ] || { rc=1; tail -5 "$out/$name.log" | sed 's/^/    /' | tee -a "$summary"; }
  return $r
}

card=$(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null \
  || true)
[ -z "$card" ] || note "card: $card"
note "revision: $(git -C "$root" rev-parse --short HEAD 2>/dev/null)$(git -C "$root" diff --quiet 2>/dev/null || echo ' (modified)')"
note "machine: $(nproc) cores, $(uname -sr); size $size, profile $profile$([ $quick = 1 ] && echo ', quick')"
note "started: $(date -u +%FT%TZ)"

cargo=(cargo --locked)
step build 420 "${cargo[@]}" build --profile "$profile" -p fbs-cli -p fbs-bench || {
  note "the build failed: nothing else runs"; exit 1; }
bin="$root/target/$profile"
"$bin/fbs" backends > "$out/backends.txt" 2>&1
grep -E '^(wgpu|vulkan)' "$out/backends.txt" | sed 's/^/device: /' | tee -a "$summary"
# Without nvidia-smi, the card is the adapter wgpu picks (the most capable one).
[ -n "$card" ] || note "card: $(sed -n 's/^wgpu  *[a-z]*  *//p' "$out/backends.txt")"

for b in wgpu vulkan; do
  step "tests-$b" 300 "${cargo[@]}" test --profile "$profile" -p "fbs-$b" --test conformance \
    -- "${tests[@]}"
done

step paper 300 "$bin/fbs-bench" paper --size "$size" "${paper_args[@]}" --out "$out/paper"
step scaling 300 "$bin/fbs-bench" scaling --size "$size" --backends cpu,wgpu,vulkan \
  "${scaling_args[@]}" --out "$out/scaling"

# Per-pass GPU times; the sphere also with depth and normals read back, to see what that costs.
for b in wgpu vulkan; do
  for s in sphere paper-256 paper-1024 bumps-1024; do
    step "stats-$b-$s" 120 "$bin/fbs" render "$s" --backend "$b" --size "$size" \
      --repeat $repeat --stats "$out/stats/$b-$s.json" -o "$out/stats/$b-$s.png"
  done
  step "stats-$b-sphere-geometry" 120 "$bin/fbs" render sphere --backend "$b" --size "$size" \
    --repeat $repeat --stats "$out/stats/$b-sphere-geometry.json" -o "$out/stats/$b-sphere-geometry.png" \
    --depth "$out/stats/$b-sphere-depth.npy" --normals "$out/stats/$b-sphere-normals.npy"
done
rm -f "$out"/stats/*.npy
if command -v python3 > /dev/null; then
  python3 - "$out/stats" > "$out/passes.csv" <<'EOF'
import glob, json, os, sys
print("file,scene,backend,device,width,height,frame_ms,gpu_ms,cull_ms,raycast_ms,hit_pixels")
for f in sorted(glob.glob(os.path.join(sys.argv[1], "*.json"))):
    d = json.load(open(f))
    p = d.get("gpu_pass_ms") or {}
    row = [os.path.basename(f), d.get("scene"), d.get("backend"), d.get("device"), d.get("width"),
           d.get("height"), d.get("frame_ms"), d.get("gpu_ms"), p.get("cull"), p.get("raycast"),
           d.get("hit_pixels")]
    print(",".join("" if v is None else '"%s"' % v if isinstance(v, str) else str(v) for v in row))
EOF
  note "passes.csv: $(($(wc -l < "$out/passes.csv") - 1)) renders"
fi
note "finished: $(date -u +%FT%TZ), ${SECONDS} s in all; $([ $rc = 0 ] && echo 'every step passed' || echo 'SOME STEPS FAILED')"
echo "$out"
exit $rc
