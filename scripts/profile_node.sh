#!/usr/bin/env bash
# Instruction counts per tracker message in surgnav_node (valgrind --tool=callgrind, repeatable on a noisy
# machine): its own ROS master on a free port, the node on bench/load_scene.yaml under callgrind, the load generator
# at PROFILE_RATE Hz per body (default 20: callgrind runs ~50x slower) for PROFILE_DURATION s (default 20) and a
# receiver on ~error_bounds (so that the ErrorBounds are serialised and sent, as in the benchmark). Two runs:
#   ours      --toggle-collect on NavigationNode::onTrackerMessage: the node's own work per message (the rules,
#             the graph insert, /tf, the watches' lookups and their publication)
#   own       the same without roscpp's publish calls (toggled off inside the ros::Publisher::publish<M> templates): the node's
#             own code, whose allocations per message should be 0 (roscpp's publish allocates per call: the
#             md5sum string it compares, the serialised buffer for each subscribed topic)
#   callback  --toggle-collect on ros::SubscriptionQueue::call: the same plus roscpp's deserialisation and dispatch
# Prints "Ir per call" and "allocations per call" (malloc / operator new inside) per run.
#   bash scripts/profile_node.sh [build_dir] [devel_dir] [ours|own|callback ...]
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build_dir=$(realpath -m "${1:-$here/build}")
devel_dir=$(realpath -m "${2:-$build_dir/devel}")
shift 2 2>/dev/null || shift $#
runs=("$@")
[ ${#runs[@]} -gt 0 ] || runs=(ours own callback)
out="$build_dir/profile_node"
mkdir -p "$out"
set +u; source "$devel_dir/setup.bash"; set -u
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI="http://127.0.0.1:$port" ROS_HOSTNAME=127.0.0.1 ROS_LOG_DIR="$out/ros_log"
pids=()
stop() { for p in "$@"; do kill -INT "$p" 2>/dev/null; done; for p in "$@"; do
  for _ in $(seq 100); do kill -0 "$p" 2>/dev/null || break; sleep 0.2; done; kill -9 "$p" 2>/dev/null; done; }
trap 'stop "${pids[@]}"' EXIT
roscore -p "$port" > "$out/roscore.log" 2>&1 & pids+=($!)
for _ in $(seq 50); do rosparam list >/dev/null 2>&1 && break; sleep 0.2; done
for run in "${runs[@]}"; do
  case $run in
    ours) toggle=(--toggle-collect='surgnav::NavigationNode::onTrackerMessage*') ;;
    own) toggle=(--toggle-collect='surgnav::NavigationNode::onTrackerMessage*' --toggle-collect='void ros::Publisher::publish<*') ;;
    callback) toggle=(--toggle-collect='ros::SubscriptionQueue::call*') ;;
    *) echo "profile_node.sh: unknown run '$run'"; exit 1 ;;
  esac
  rm -f "$out/callgrind.$run.out"*
  valgrind --tool=callgrind "${toggle[@]}" --callgrind-out-file="$out/callgrind.$run.out" \
    "$devel_dir/lib/surgnav/surgnav_node" __name:=surgnav_load _scene:="$here/bench/load_scene.yaml" \
    _calibration_file:=none > "$out/node.$run.log" 2>&1 & node=$!; pids+=($node)
  for _ in $(seq 300); do rosservice list 2>/dev/null | grep -q /surgnav_load/lookup && break; sleep 0.2; done
  rosparam set /load/done false; rosparam set /load/receiver_ready false
  "$build_dir/bench/load_receiver" _mode:=error_bounds _topic:=/surgnav_load/error_bounds _label:=profile \
    _stamps_file:="$out/stamps" > "$out/receiver.$run.log" 2>&1 & rpid=$!; pids+=($rpid)
  "$build_dir/bench/load_generator" _mode:=pose _rate:="${PROFILE_RATE:-20}" _warmup:=3 \
    _duration:="${PROFILE_DURATION:-20}" _stamps_file:="$out/stamps" _wait_receiver:=true > "$out/generator.$run.log" 2>&1
  wait "$rpid"
  grep -E "^latency profile: [0-9]+ messages" "$out/receiver.$run.log"
  # Dump the counters while the node runs: under valgrind its SIGINT shutdown can outlast the stop's patience,
  # and a killed callgrind writes nothing.
  callgrind_control --dump "$node" > /dev/null
  dump=""
  for _ in $(seq 100); do dump=$(ls "$out/callgrind.$run.out".* 2>/dev/null | head -1); [ -n "$dump" ] && break; sleep 0.2; done
  stop "$node"
  echo -n "node $run: "
  /usr/bin/python3 "$here/scripts/callgrind_per_call.py" "${dump:-$out/callgrind.$run.out}" "surgnav::TrackedBody::ingest"
done
