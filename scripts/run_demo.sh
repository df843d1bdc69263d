#!/usr/bin/env bash
# The main job of `make demo`: a ROS master on a free port, the node and the simulated tracker
# (launch/demo.launch), and the scripted session (scripts/demo_session.py). Everything started here is
# stopped on exit; the exit status is the session's.
# SCENARIO=robot (make demo SCENARIO=robot): the node on config/robot_us_scene.yaml beside the simulated arm and
# scripts/demo_robot_session.py instead (doc/robot.md).
set -uo pipefail
build_dir=$(realpath -m "${1:-build}")
devel_dir=$(realpath -m "${2:-$build_dir/devel}")
out="$build_dir/demo"
scenario="${SCENARIO:-default}"
case "$scenario" in
  default) session=demo_session.py; scene_arg=(); what="the session takes about two minutes" ;;
  robot) session=demo_robot_session.py; what="about 40 s of robot sweep"
         scene_arg=(scene:="$(realpath "$(dirname "$0")/../config/robot_us_scene.yaml")") ;;
  *) echo "surgnav demo: unknown SCENARIO '$scenario' (default or robot)"; exit 2 ;;
esac
mkdir -p "$out"
set +u; source "$devel_dir/setup.bash"; set -u
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI="http://127.0.0.1:$port" ROS_HOSTNAME=127.0.0.1 ROS_LOG_DIR="$out/ros_log"
calibration="$out/calibration.yaml"
rm -f "$calibration" "$calibration.bak"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null; done; sleep 1; for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done; }
trap cleanup EXIT
roscore -p "$port" > "$out/roscore.log" 2>&1 & pids+=($!)
for _ in $(seq 50); do rosparam list >/dev/null 2>&1 && break; sleep 0.2; done
# IGTL=true (make demo igtl=true) also starts the OpenIGTLink bridge: connect 3D Slicer to localhost:18944.
roslaunch surgnav demo.launch calibration_file:="$calibration" igtl:="${IGTL:-false}" "${scene_arg[@]}" \
  > "$out/launch.log" 2>&1 & pids+=($!)
echo "surgnav demo ($scenario): node + simulated tracker started (logs in $out); $what"
[ "${IGTL:-false}" = true ] && echo "surgnav demo: OpenIGTLink bridge on port 18944: connect 3D Slicer (OpenIGTLinkIF, client, localhost:18944)"
/usr/bin/python3 "$(dirname "$0")/$session" --out "$out"
status=$?
[ $status -eq 0 ] || { echo "--- launch log (tail)"; tail -30 "$out/launch.log"; }
exit $status
