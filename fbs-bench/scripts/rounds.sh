#!/bin/bash
# The frame-time ratios paper-1024 / paper-0 and paper-16384 / paper-0 in interleaved rounds:
# `fbs render SCENE --size 1024x1024 --repeat "$repeat" --threads 2 --stats FILE` for paper-0,
# paper-1024 and paper-16384 one after another, ROUNDS times, so that runs seconds apart are
# paired and a machine whose speed drifts slows all three alike. Writes frames.csv (every frame of every round) and
# prints the ratios; summarise.py reads only frames.csv.
#   usage: [REPEAT=K] rounds.sh FBS_BINARY ROUNDS OUT_DIR   (K frames per run, default 7)
set -euo pipefail
fbs=$1; rounds=$2; out=$3; repeat=${REPEAT:-7}
mkdir -p "$out"
tmp=$(mktemp -d)
echo "round,scene,frame,frame_ms,median_ms" > "$out/frames.csv"
for i in $(seq "$rounds"); do
  for s in paper-0 paper-1024 paper-16384; do
    "$fbs" render "$s" --size 1024x1024 --repeat "$repeat" --threads 2 --stats "$tmp/s.json" -o "$tmp/x.png" > /dev/null 2>&1
    python3 - "$i" "$s" "$tmp/s.json" >> "$out/frames.csv" <<'PY'
import json, sys
i, s, f = sys.argv[1:]
d = json.load(open(f))
for k, ms in enumerate(d["frame_ms_all"]):
    print(f"{i},{s},{k},{ms:.4f},{d['frame_ms']:.4f}")
PY
  done
done
rm -r "$tmp"
python3 "$(dirname "$0")/summarise.py" "$out/frames.csv"
