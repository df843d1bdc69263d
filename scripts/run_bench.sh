#!/usr/bin/env bash
# Runs every benchmark binary and prints one line "ratio <name> <ours/peer>" per comparison (lower is better).
# Benchmarks are registered in pairs "<name>/ours" and "<name>/peer"; both run in the same process and
# the ratio uses the median real time of the repetitions.
set -euo pipefail
build_dir=${1:-build}
out="$build_dir/bench_results"
mkdir -p "$out"
status=0
for bin in "$build_dir"/bench/*; do
  [ -x "$bin" ] || continue
  name=$(basename "$bin")
  echo "== $name"
  "$bin" --benchmark_repetitions="${BENCH_REPETITIONS:-5}" --benchmark_report_aggregates_only=true \
    --benchmark_min_time="${BENCH_MIN_TIME:-0.2}" --benchmark_out="$out/$name.json" --benchmark_out_format=json \
    > "$out/$name.txt" 2>&1 || { cat "$out/$name.txt"; status=1; continue; }
  grep -E "_median" "$out/$name.txt" || true
done
/usr/bin/python3 "$(dirname "$0")/bench_ratios.py" "$out"/*.json
exit $status
