#!/usr/bin/env bash
# The node-level load benchmark (README, Benchmarks; run by scripts/run_bench.sh and `make bench`): its own ROS
# master on a free port; bench/load_generator publishes the ten bodies of bench/load_scene.yaml at 1 kHz each
# (10 000 PoseStamped/s, stamped with their send time) for LOAD_WARMUP s (default 5) + LOAD_DURATION s measured
# (default 60), three times, against:
#   1. surgnav_node (load scene, 5 on_update watches), bench/load_receiver on its ~error_bounds;
#   2. bench/load_relay (subscribe, republish), the same receiver on the relayed poses of the watched tools;
#   3. bench/load_tf2_peer (tf2_ros::TransformListener + the watches' bare lookups) fed the same poses on /tf;
#   and (LOAD_TWO_NODES=0 skips it) the same load split between two surgnav_node processes (doc/scaling.md).
# Prints per phase the latency p50/p99/max, drops and out-of-order messages per watch, and the CPU per 1e5 tracker
# messages; writes the ratio sides (ingest_latency_p99_vs_relay, ingest_cpu_vs_tf2_listener) as JSON for
# scripts/bench_ratios.py into <build>/bench_results. Everything started here is stopped on exit.
#   bash scripts/run_load_bench.sh [build_dir] [devel_dir]          the benchmark
#   bash scripts/run_load_bench.sh --soak [build_dir] [devel_dir]   `make soak`: surgnav_node only, LOAD_DURATION
#                                                                  (default 600 s) after 20 s warm-up, RSS and CPU
#                                                                  every 30 s (target: RSS growth < 1 MB)
set -uo pipefail
soak=false
if [ "${1:-}" = "--soak" ]; then soak=true; shift; fi
here=$(cd "$(dirname "$0")/.." && pwd)
build_dir=$(realpath -m "${1:-$here/build}")
devel_dir=$(realpath -m "${2:-$build_dir/devel}")
out="$build_dir/bench_results"
mkdir -p "$out"
bench="$build_dir/bench"
node="$devel_dir/lib/surgnav/surgnav_node"
for b in "$bench/load_generator" "$bench/load_receiver" "$bench/load_relay" "$bench/load_tf2_peer" "$node"; do
  [ -x "$b" ] || { echo "run_load_bench: $b is not built (cmake --build $build_dir --target surgnav_benchmarks)"; exit 1; }
done
if $soak; then
  duration=${LOAD_DURATION:-600}; warmup=${LOAD_WARMUP:-20}
else
  duration=${LOAD_DURATION:-60}; warmup=${LOAD_WARMUP:-5}
fi
set +u; source "$devel_dir/setup.bash"; set -u
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI="http://127.0.0.1:$port" ROS_HOSTNAME=127.0.0.1 ROS_LOG_DIR="$out/ros_log_load"
pids=()
# Every process is started with setsid (its own process group, pid = group id), so that stopping it also stops
# what it spawned (roscore's rosmaster and rosout) and a Ctrl-C reaches this script, which stops them in order.
stop() { for p in "$@"; do kill -INT -- "-$p" 2>/dev/null; done; for p in "$@"; do
  for _ in $(seq 30); do kill -0 -- "-$p" 2>/dev/null || break; sleep 0.1; done; kill -9 -- "-$p" 2>/dev/null; done; }
cleanup() { [ ${#pids[@]} -gt 0 ] && stop "${pids[@]}"; pids=(); }
trap cleanup EXIT
trap 'exit 130' INT TERM
setsid roscore -p "$port" > "$out/load_roscore.log" 2>&1 & pids+=($!)
for _ in $(seq 50); do rosparam list >/dev/null 2>&1 && break; sleep 0.2; done
status=0

# One measured run: $1 label, $2 pid under test, $3 generator mode, $4 receiver mode ("" = none), then
# generator parameters.
measure() {
  local label=$1 pid=$2 mode=$3 receiver=$4; shift 4
  local stamps="$out/load_${label}.stamps" rpid=""
  rm -f "$stamps"
  rosparam set /load/done false; rosparam set /load/receiver_ready false
  if [ -n "$receiver" ]; then
    setsid "$bench/load_receiver" _mode:="$receiver" _label:="$label" _stamps_file:="$stamps" \
      _expected_duration:="$((duration + warmup))" "${RECEIVER_ARGS[@]}" > "$out/load_${label}_receiver.log" 2>&1 &
    rpid=$!; pids+=($rpid)
  fi
  "$bench/load_generator" _mode:="$mode" _label:="$label" _duration:="$duration" _warmup:="$warmup" \
    _cpu_pid:="$pid" _stamps_file:="$stamps" _wait_receiver:="$([ -n "$receiver" ] && echo true || echo false)" "$@" \
    > "$out/load_${label}_generator.log" 2>&1
  grep -E "^(load|soak)" "$out/load_${label}_generator.log" || { cat "$out/load_${label}_generator.log"; status=1; }
  if [ -n "$rpid" ]; then
    wait "$rpid" || status=1
    grep -E "^latency" "$out/load_${label}_receiver.log" || { cat "$out/load_${label}_receiver.log"; status=1; }
  fi
}

# start_node [name] [scene]: surgnav_node as /<name> (default surgnav_load, bench/load_scene.yaml); sets node_pid.
start_node() {
  local name=${1:-surgnav_load} scene=${2:-$here/bench/load_scene.yaml}
  setsid "$node" __name:="$name" _scene:="$scene" _calibration_file:=none > "$out/load_node_$name.log" 2>&1 &
  node_pid=$!; pids+=($node_pid)
  for _ in $(seq 100); do rosservice list 2>/dev/null | grep -q "/$name/lookup" && break; sleep 0.1; done
}

echo "== load: 10 bodies x 1 kHz, 5 on_update watches; ${warmup} s warm-up + ${duration} s measured per run"
RECEIVER_ARGS=(_topic:=/surgnav_load/error_bounds)
if $soak; then
  start_node
  measure soak "$node_pid" pose error_bounds _rss_interval:=30
  stop "$node_pid"
  exit $status
fi
start_node
RECEIVER_ARGS+=(_json:="$out/load_latency_ours.json" _ratio:=ingest_latency_p99_vs_relay/ours)
measure surgnav "$node_pid" pose error_bounds _cpu_json:="$out/load_cpu_ours.json" _cpu_ratio:=ingest_cpu_vs_tf2_listener/ours
stop "$node_pid"

# The two-node split (doc/scaling.md, "How a larger setup splits"): the same ten bodies shared by two nodes by
# tool, each also subscribing the patient reference its watches need: A has patient_ref tool1 tool2 body6 body7
# and watches 1-2, B patient_ref tool3 tool4 tool5 body8 body9 and watches 3-5. CPU is the sum of both nodes.
if [ "${LOAD_TWO_NODES:-1}" != 0 ]; then
  split="$here/scripts/split_load_scene.py"
  /usr/bin/python3 "$split" "$here/bench/load_scene.yaml" "$out/load_scene_a.yaml" patient_ref tool1 tool2 body6 body7 &&
    /usr/bin/python3 "$split" "$here/bench/load_scene.yaml" "$out/load_scene_b.yaml" patient_ref tool3 tool4 tool5 body8 body9 ||
    status=1
  start_node surgnav_load_a "$out/load_scene_a.yaml"; a_pid=$node_pid
  start_node surgnav_load_b "$out/load_scene_b.yaml"; b_pid=$node_pid
  rosparam set /load/done false; rosparam set /load/receiver_b_ready false
  setsid "$bench/load_receiver" _mode:=error_bounds _label:=two_nodes_b _stamps_file:="$out/load_two_nodes.stamps" \
    _expected_duration:="$((duration + warmup))" _topic:=/surgnav_load_b/error_bounds _watches:=2,3,4 \
    _node:=/surgnav_load_b _ready_param:=/load/receiver_b_ready > "$out/load_two_nodes_b_receiver.log" 2>&1 &
  rb_pid=$!; pids+=($rb_pid)
  for _ in $(seq 150); do [ "$(rosparam get /load/receiver_b_ready 2>/dev/null)" = true ] && break; sleep 0.2; done
  RECEIVER_ARGS=(_topic:=/surgnav_load_a/error_bounds _watches:=0,1 _node:=/surgnav_load_a)
  measure two_nodes "$a_pid" pose error_bounds _cpu_pids:="$b_pid"
  wait "$rb_pid" || status=1
  grep -E "^latency" "$out/load_two_nodes_b_receiver.log" | grep -v "_tip_in_ct" || { cat "$out/load_two_nodes_b_receiver.log"; status=1; }
  stop "$a_pid" "$b_pid"
fi

setsid "$bench/load_relay" > "$out/load_relay.log" 2>&1 & relay_pid=$!; pids+=($relay_pid)
RECEIVER_ARGS=(_json:="$out/load_latency_peer.json" _ratio:=ingest_latency_p99_vs_relay/peer)
measure relay "$relay_pid" pose relay
stop "$relay_pid"

setsid "$bench/load_tf2_peer" > "$out/load_tf2_peer.log" 2>&1 & tf2_pid=$!; pids+=($tf2_pid)
measure tf2_listener "$tf2_pid" tf "" _cpu_json:="$out/load_cpu_peer.json" _cpu_ratio:=ingest_cpu_vs_tf2_listener/peer
stop "$tf2_pid"
grep -E "^load_tf2_peer" "$out/load_tf2_peer.log" || true
exit $status
