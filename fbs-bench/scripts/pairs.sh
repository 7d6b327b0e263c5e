#!/bin/bash
# Interleaved A/B pairs of `fbs render` (wall time, 2 threads, 1024x1024): for each scene, PAIRS
# times binary A then binary B, each `--repeat K`; per pair the ratio B/A of the medians of the
# frames from index SKIP on, and of the fastest frames. Prints, per scene, the median of the pairs'
# ratios, the median of each side's medians, and whether every pair rendered the same image.
#   usage: [REPEAT=K] [SKIP=S] [EXTRA="--method analytic"] pairs.sh FBS_A FBS_B PAIRS SCENE...
#   REPEAT=16 SKIP=4: warm frames only (frames 4-15; in a fresh process the first frames of a
#   1024x1024 render page-fault their output buffers in);
#   REPEAT=7 SKIP=0: the median that `--repeat 7` reports itself.
set -euo pipefail
A=$1; B=$2; pairs=$3; shift 3
repeat=${REPEAT:-16}; skip=${SKIP:-4}; extra=${EXTRA:-}
tmp=$(mktemp -d)
for s in "$@"; do
  : > "$tmp/pairs"
  for _ in $(seq "$pairs"); do
    for side in A B; do
      bin=${!side}
      # shellcheck disable=SC2086
      "$bin" render "$s" --size 1024x1024 --repeat "$repeat" --threads 2 $extra \
        -o "$tmp/x.png" --stats "$tmp/$side.json" > /dev/null 2>&1
    done
    python3 - "$tmp/A.json" "$tmp/B.json" "$skip" >> "$tmp/pairs" <<'PY'
import json, statistics as st, sys
a, b = (json.load(open(f)) for f in sys.argv[1:3])
k = int(sys.argv[3])
wa, wb = st.median(a["frame_ms_all"][k:]), st.median(b["frame_ms_all"][k:])
print(wb / wa, min(b["frame_ms_all"]) / min(a["frame_ms_all"]), wa, wb, a["image_hash"] == b["image_hash"])
PY
  done
  python3 - "$s" "$tmp/pairs" <<'PY'
import statistics as st, sys
s, f = sys.argv[1:]
v = [l.split() for l in open(f) if l.strip()]
m = lambda i: st.median(float(x[i]) for x in v)
print(f"{s}: B/A {m(0):.3f} (fastest frames {m(1):.3f}); A {m(2):.2f} ms, B {m(3):.2f} ms; "
      f"same image in every pair: {all(x[4] == 'True' for x in v)} ({len(v)} pairs)")
PY
done
rm -r "$tmp"
