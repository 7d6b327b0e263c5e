#!/bin/bash
# Whether two fbs binaries render the same frames: image hash, cell and term counters, and the
# depth and normal files byte for byte, on the built-in scenes, every example and the perspective
# and CSG scenes of fbs-bench/scenes at N = 64, at 256x256 on one thread, with AVX-512, AVX2 and
# no packets. Prints the differences; exits 1 if any.
# With --gpu: the GPU backends (wgpu and vulkan) instead of the packet widths, at 128x128, both
# with depth and normals and with the image alone (counters and image hash), on the scenes
# below paper-16384.
#   usage: same-frames.sh FBS_A FBS_B [--gpu]
set -uo pipefail
A=$1; B=$2; rc=0
gpu=${3:-}
tmp=$(mktemp -d)
root=$(cd "$(dirname "$0")/../.." && pwd)
scenes=(sphere paper-0 paper-16 paper-1024 paper-16384 bumps-16 bumps-256 "$root"/examples/*.toml
  "$root"/fbs-bench/scenes/ball-persp-64.toml "$root"/fbs-bench/scenes/ball-csg-64.toml)
variants=(avx512 avx2 off)
if [ "$gpu" = --gpu ]; then
  export NODEVICE_SELECT=1
  scenes=(sphere paper-0 paper-16 paper-1024 bumps-16 bumps-256 "$root"/examples/*.toml)
  variants=(wgpu vulkan wgpu-image vulkan-image)
elif [ -n "$gpu" ]; then
  echo "same-frames.sh: unknown option $gpu" >&2; exit 2
fi
for s in "${scenes[@]}"; do
  for pk in "${variants[@]}"; do
    case $pk in
      *-image) how=(--backend "${pk%-image}" --size 128x128) ;;
      wgpu|vulkan) how=(--backend $pk --size 128x128 --depth "$tmp/@SIDE@-d.npy" --normals "$tmp/@SIDE@-n.npy") ;;
      *) how=(--size 256x256 --threads 1 --packets $pk --depth "$tmp/@SIDE@-d.npy" --normals "$tmp/@SIDE@-n.npy") ;;
    esac
    for side in A B; do
      rm -f "$tmp/$side-d.npy" "$tmp/$side-n.npy"
      "${!side}" render "$s" "${how[@]//@SIDE@/$side}" -o "$tmp/$side.png" --stats "$tmp/$side.json" \
        > /dev/null 2>&1 || { echo "render failed: $side $s $pk"; rc=1; }
    done
    key() { python3 -c "import json,sys;d=json.load(open(sys.argv[1]));print(d['image_hash'],d['cell_tests'],d['terms_evaluated'])" "$1"; }
    # Two files the same, or both absent (an image-only frame).
    same() { { [ ! -e "$1" ] && [ ! -e "$2" ]; } || cmp -s "$1" "$2"; }
    if [ "$(key "$tmp/A.json")" != "$(key "$tmp/B.json")" ] || ! same "$tmp/A-d.npy" "$tmp/B-d.npy" \
        || ! same "$tmp/A-n.npy" "$tmp/B-n.npy"; then
      echo "differs: $(basename "$s") $pk"; rc=1
    fi
  done
done
rm -r "$tmp"
echo "same-frames: $([ $rc = 0 ] && echo all the same || echo DIFFERENCES)"
exit $rc
