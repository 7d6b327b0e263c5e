#!/usr/bin/env bash
# A fuzz campaign: every target in turn, one at a time, through run.sh.
#
#   tests/fuzz/campaign.sh [RUNS] [SECONDS] [TARGET...]
#
# RUNS: executions per target (default 1000000). SECONDS: a time box per target (default 0, no
# box); a target that reaches it stops short of RUNS, and the table says so. TARGETs default to
# all six. Each target's libFuzzer log goes to tests/fuzz/logs/TARGET.log; at the end a table
# gives, per target, the executions made, the seconds, the executions per second, the peak
# memory, and the findings (files in tests/fuzz/artifacts/TARGET/). Exit status 1 if any target
# found something or did not finish.
set -uo pipefail
cd "$(dirname "$0")"
runs=${1:-1000000}
secs=${2:-0}
shift $(( $# >= 2 ? 2 : $# ))
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(scene expr combine lower_render render_tiles animated)
mkdir -p logs
status=0
rows=()
for t in "${targets[@]}"; do
  mkdir -p "artifacts/$t"
  before=$(ls "artifacts/$t" | wc -l)
  ./run.sh "$t" "$runs" -max_total_time="$secs" >"logs/$t.log" 2>&1
  rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "logs/$t.log" | tail -1 | grep -o '[0-9]*$')
  time_s=$(grep -oE 'Done [0-9]+ runs in [0-9]+ second' "logs/$t.log" | tail -1 | awk '{print $5}')
  rss=$(grep -o 'stat::peak_rss_mb: *[0-9]*' "logs/$t.log" | tail -1 | grep -o '[0-9]*$')
  after=$(ls "artifacts/$t" | wc -l)
  found=$((after - before))
  execs=${execs:-0}
  note=""
  [ "$rc" -ne 0 ] && { note="exit $rc (see logs/$t.log)"; status=1; }
  [ "$found" -ne 0 ] && status=1
  [ "$execs" -lt "$runs" ] && [ -z "$note" ] && note="stopped by the time box, short of $runs"
  rate=""
  [ -n "${time_s:-}" ] && [ "${time_s:-0}" -gt 0 ] && rate=$((execs / time_s))
  rows+=("$(printf '%-13s %12s %8s %10s %8s %9s  %s' "$t" "$execs" "${time_s:-?}" "${rate:-?}" "${rss:-?}" "$found" "$note")")
done
printf '%-13s %12s %8s %10s %8s %9s  %s\n' target executions seconds execs/s rss_mb findings note
printf '%s\n' "${rows[@]}"
exit $status
