#!/usr/bin/env bash
# Instruction counts per operation of the core's hot path (bench/profile_core.cpp) under callgrind: repeatable on
# a shared, noisy machine, so optimisations are decided on them (the timings of make bench confirm). Prints one line
# "Ir <operation> <instructions per iteration>" per operation (node_tick: also per tracker message, /10).
#   bash scripts/profile_core.sh [build_dir] [operation ...]     (default: every operation)
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build_dir=$(realpath -m "${1:-$here/build}")
shift || true
bin="$build_dir/bench/profile_core"
[ -x "$bin" ] || { echo "profile_core.sh: $bin is not built (cmake --build $build_dir --target surgnav_benchmarks)"; exit 1; }
command -v valgrind >/dev/null || { echo "profile_core.sh: valgrind is not installed (apt-get install valgrind; not in the install list: profiling only)"; exit 1; }
ops=("$@")
[ ${#ops[@]} -gt 0 ] || ops=(chain chain_tf2 latest latest_nomemo latest_tf2 interpolated interpolated_tf2 insert insert_tf2 node_tick)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for op in "${ops[@]}"; do
  n=20000
  [ "$op" = node_tick ] && n=2000
  valgrind --tool=callgrind --toggle-collect='*profileLoop*' --callgrind-out-file="$out/$op.out" "$bin" "$op" "$n" \
    > "$out/$op.log" 2>&1 || { cat "$out/$op.log"; exit 1; }
  total=$(grep -oE "Collected : [0-9]+" "$out/$op.log" | grep -oE "[0-9]+$")
  if [ "$op" = node_tick ]; then
    awk -v t="$total" -v n="$n" -v op="$op" 'BEGIN { printf "Ir %s %.0f (per tracker message %.0f)\n", op, t / n, t / n / 10 }'
  else
    awk -v t="$total" -v n="$n" -v op="$op" 'BEGIN { printf "Ir %s %.0f\n", op, t / n }'
  fi
  [ -n "${PROFILE_KEEP:-}" ] && cp "$out/$op.out" "$PROFILE_KEEP/callgrind.$op.out" 2>/dev/null
done
exit 0
