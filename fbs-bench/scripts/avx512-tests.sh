#!/bin/bash
# The CPU backend's tests that compare its AVX-512 paths (eight-lane ray packets, phase 1's
# coarse filter, the cells' sphere columns and slopes) with the portable ones, required to run:
# on a CPU without AVX-512 they fail instead of passing on the portable paths alone. Run it on
# hardware with AVX-512 (for example the host of a GPU machine).
#   usage: fbs-bench/scripts/avx512-tests.sh [cargo test args]
set -euo pipefail
cd "$(dirname "$0")/../.."
grep -q avx512f /proc/cpuinfo || echo "avx512-tests: this CPU lacks AVX-512; the tests will fail"
FBS_REQUIRE_AVX512=1 cargo test --profile ci --locked -p fbs-cpu "$@"
