#!/bin/bash
# Whether two fbs binaries render the same frames: image hash, cell and term counters, and the
# depth and normal files byte for byte, on the built-in scenes and every example, at 256x256 on
# one thread, with AVX-512, AVX2 and no packets. Prints the differences; exits 1 if any.
#   usage: same-frames.sh FBS_A FBS_B
set -uo pipefail
A=$1; B=$2; rc=0
tmp=$(mktemp -d)
root=$(cd "$(dirname "$0")/../.." && pwd)
for s in sphere paper-0 paper-16 paper-1024 paper-16384 bumps-16 bumps-256 "$root"/examples/*.toml; do
  for pk in avx512 avx2 off; do
    for side in A B; do
      "${!side}" render "$s" --size 256x256 --threads 1 --packets $pk -o "$tmp/$side.png" \
        --depth "$tmp/$side-d.npy" --normals "$tmp/$side-n.npy" --stats "$tmp/$side.json" \
        > /dev/null 2>&1 || { echo "render failed: $side $s $pk"; rc=1; }
    done
    key() { python3 -c "import json,sys;d=json.load(open(sys.argv[1]));print(d['image_hash'],d['cell_tests'],d['terms_evaluated'])" "$1"; }
    if [ "$(key "$tmp/A.json")" != "$(key "$tmp/B.json")" ] || ! cmp -s "$tmp/A-d.npy" "$tmp/B-d.npy" \
        || ! cmp -s "$tmp/A-n.npy" "$tmp/B-n.npy"; then
      echo "differs: $(basename "$s") --packets $pk"; rc=1
    fi
  done
done
rm -r "$tmp"
echo "same-frames: $([ $rc = 0 ] && echo all the same || echo DIFFERENCES)"
exit $rc
