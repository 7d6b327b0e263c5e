#!/usr/bin/env bash
# Run one fuzz target: tests/fuzz/run.sh TARGET [RUNS] [EXTRA libFuzzer FLAGS...]
#
# TARGET is scene, expr, combine, lower_render, render_tiles or animated; RUNS defaults to
# 1000000 executions. The working corpus grows in tests/fuzz/corpus/TARGET (not committed),
# seeded from tests/fuzz/seeds/TARGET (committed; regenerate with make_seeds.py); crashes,
# timeouts and out-of-memory inputs land in tests/fuzz/artifacts/TARGET/. Needs
# `cargo install cargo-fuzz`; RUSTC_BOOTSTRAP=1 lets the stable toolchain take the nightly-only
# flags cargo-fuzz passes.
#
# Sanitizer: AddressSanitizer on every target. The targets that render (lower_render,
# render_tiles, animated) reach fbs-cpu's unsafe code (raw-pointer writes into the frame, vector
# intrinsics, unchecked float-to-int conversions); the parser targets reach safe Rust only, but
# share the one instrumented build (a build per sanitizer would compile everything twice).
# FBS_FUZZ_SANITIZER=none runs without one (faster, for long parser-only campaigns).
# FBS_FUZZ_TIMEOUT (seconds, default 10) is libFuzzer's hang limit, which counts wall-clock time:
# raise it when the campaign shares a busy machine at a low priority, where a starved input
# can take 10 s of wall time without being slow.
# Overflow checks and debug assertions are on (cargo fuzz's default build).
set -euo pipefail
cd "$(dirname "$0")"
t=${1:?usage: run.sh scene|expr|combine|lower_render|render_tiles|animated [RUNS] [FLAGS...]}
runs=${2:-1000000}
shift $(( $# >= 2 ? 2 : 1 ))
case $t in
  expr | combine) max_len=2048 dict=dicts/$t.dict ;;
  scene | lower_render | render_tiles | animated) max_len=4096 dict=dicts/scene.dict ;;
  *) echo "unknown target $t" >&2; exit 2 ;;
esac
san=${FBS_FUZZ_SANITIZER:-address}
mkdir -p "corpus/$t"
exec env RUSTC_BOOTSTRAP=1 cargo fuzz run -s "$san" --fuzz-dir . "$t" "corpus/$t" "seeds/$t" -- \
  -runs="$runs" -max_len="$max_len" -timeout="${FBS_FUZZ_TIMEOUT:-10}" -rss_limit_mb=2048 -dict="$dict" \
  -print_final_stats=1 "$@"
