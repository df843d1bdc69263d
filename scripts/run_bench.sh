#!/usr/bin/env bash
# Runs every benchmark binary (build/bench/bench_*) and prints one line "ratio <name> <ours/peer>" per
# comparison (lower is better). Benchmarks are registered in pairs "<name>/ours" and "<name>/peer"; both run
# in the same process and the ratio uses the median real time of the repetitions.
# For the ROS service benchmark a ROS master is started on a free port with surgnav_node (default scene)
# and the echo service beside it; all of them are stopped on exit. Then the node-level load benchmark
# (scripts/run_load_bench.sh: latency against a relay, CPU against a tf2 listener; LOAD_DURATION=0 skips it).
set -uo pipefail
build_dir=$(realpath -m "${1:-build}")
devel_dir=$(realpath -m "${2:-$build_dir/devel}")
out="$build_dir/bench_results"
mkdir -p "$out"
rm -f "$out"/*.json
status=0
pids=()
# Each process in its own process group (setsid: pid = group id), stopped with what it spawned (roscore's
# rosmaster and rosout); SIGKILL only for what has not exited 3 s after SIGINT.
cleanup() { [ ${#pids[@]} -gt 0 ] || return 0; for p in "${pids[@]}"; do kill -INT -- "-$p" 2>/dev/null; done
  for p in "${pids[@]}"; do for _ in $(seq 30); do kill -0 -- "-$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 -- "-$p" 2>/dev/null; done; pids=(); }
trap cleanup EXIT
trap 'exit 130' INT TERM
if [ -x "$build_dir/bench/bench_lookup_service" ] && [ -f "$devel_dir/setup.bash" ]; then
  set +u; source "$devel_dir/setup.bash"; set -u
  port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  export ROS_MASTER_URI="http://127.0.0.1:$port" ROS_HOSTNAME=127.0.0.1 ROS_LOG_DIR="$out/ros_log"
  setsid roscore -p "$port" > "$out/roscore.log" 2>&1 & pids+=($!)
  for _ in $(seq 50); do rosparam list >/dev/null 2>&1 && break; sleep 0.2; done
  setsid "$devel_dir/lib/surgnav/surgnav_node" _scene:="$(dirname "$0")/../config/default_scene.yaml" _calibration_file:=none \
    > "$out/node.log" 2>&1 & pids+=($!)
  setsid "$build_dir/bench/echo_lookup_service" > "$out/echo.log" 2>&1 & pids+=($!)
fi
for bin in "$build_dir"/bench/bench_*; do
  [ -x "$bin" ] || continue
  name=$(basename "$bin")
  echo "== $name"
  reps=${BENCH_REPETITIONS:-5}
  [ "$name" = bench_lookup_service ] && reps=1  # 10 000 calls per side, once
  "$bin" --benchmark_repetitions="$reps" --benchmark_report_aggregates_only="$([ "$reps" -gt 1 ] && echo true || echo false)" \
    --benchmark_min_time="${BENCH_MIN_TIME:-0.2}" --benchmark_out="$out/$name.json" --benchmark_out_format=json \
    > "$out/$name.txt" 2>&1 || { cat "$out/$name.txt"; status=1; continue; }
  grep -E "_median|p50|/ours|/peer" "$out/$name.txt" | grep -vE "_mean|_stddev|_cv" || true
done
# The node-level load benchmark (scripts/run_load_bench.sh, its own master): LOAD_DURATION s per run (default 60;
# 0 skips it). The service benchmark's master and node are stopped first, so that they do not share the cores.
if [ "${LOAD_DURATION:-60}" != 0 ]; then
  cleanup
  pids=()
  bash "$(dirname "$0")/run_load_bench.sh" "$build_dir" "$devel_dir" || status=1
fi
/usr/bin/python3 "$(dirname "$0")/bench_ratios.py" "$out"/*.json || status=1
exit $status
