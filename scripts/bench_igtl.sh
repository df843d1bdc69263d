#!/usr/bin/env bash
# Latency and CPU of surgnav_igtl_bridge at 50 Hz with 5 watches: its own ROS master on a free port,
# surgnav_node on bench/igtl_bench_scene.yaml, the simulated tracker at 100 Hz (no occlusions), the bridge
# (rate 50 Hz, any free OpenIGTLink port) and scripts/igtl_latency_client.py for DURATION s (default 20).
# Everything started here is stopped on exit.
#   bash scripts/bench_igtl.sh [build_dir] [devel_dir]
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build_dir=$(realpath -m "${1:-$here/build}")
devel_dir=$(realpath -m "${2:-$here/devel}")
out="$build_dir/bench_igtl"
mkdir -p "$out"
set +u; source "$devel_dir/setup.bash"; set -u
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI="http://127.0.0.1:$port" ROS_HOSTNAME=127.0.0.1 ROS_LOG_DIR="$out/ros_log"
scene="$here/bench/igtl_bench_scene.yaml"
bin="$devel_dir/lib/surgnav"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null; done; sleep 1; for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done; }
trap cleanup EXIT
roscore -p "$port" > "$out/roscore.log" 2>&1 & pids+=($!)
for _ in $(seq 50); do rosparam list >/dev/null 2>&1 && break; sleep 0.2; done
"$bin/surgnav_node" __name:=surgnav _scene:="$scene" _calibration_file:=none > "$out/node.log" 2>&1 & node_pid=$!; pids+=($node_pid)
"$bin/surgnav_sim_tracker" _scene:="$scene" _rate:=100 _occlusions:=false > "$out/sim.log" 2>&1 & pids+=($!)
"$bin/surgnav_igtl_bridge" __name:=surgnav_igtl_bridge _scene:="$scene" _igtl_port:=0 _rate:=50 > "$out/bridge.log" 2>&1 & bridge_pid=$!; pids+=($bridge_pid)
igtl_port=""
for _ in $(seq 100); do igtl_port=$(rosparam get /surgnav_igtl_bridge/bound_port 2>/dev/null) && break; sleep 0.1; done
[ -n "$igtl_port" ] || { echo "bench_igtl: the bridge did not start"; tail -20 "$out/bridge.log"; exit 1; }
echo "bench_igtl: node, simulated tracker (100 Hz), bridge (50 Hz, port $igtl_port) started; measuring ${DURATION:-20} s"
/usr/bin/python3 "$here/scripts/igtl_latency_client.py" --port "$igtl_port" --duration "${DURATION:-20}" \
  --bridge-pid "$bridge_pid" --node-pid "$node_pid"
