#!/usr/bin/env bash
# The main job of `make demo`: a ROS master on a free port, the node and the simulated tracker
# (launch/demo.launch), and the scripted session (scripts/demo_session.py). Everything started here is
# stopped on exit; the exit status is the session's.
# SCENARIO=robot (make demo SCENARIO=robot): the node on config/robot_hand_eye_scene.yaml beside the simulated arm
# (config/robot_demo_sim.yaml: hand-eye poses first) and scripts/demo_robot_session.py instead (doc/robot.md).
# SCENARIO=motion: two simulated trackers 15 ms apart, a clock calibration (config/motion_scene.yaml,
# scripts/demo_motion_session.py; doc/time.md). SCENARIO=us: a tracked ultrasound probe calibrated on a cross-wire,
# then a lesion navigated in pixels (config/us_scene.yaml, scripts/demo_us_session.py; doc/ultrasound.md). Both
# sessions are their own simulated devices (scripts/sim_devices.py): the node starts without surgnav_sim_tracker.
# SCENARIO=bump (make demo SCENARIO=bump): the consistency scene with a knocked patient reference
# (config/consistency_scene.yaml, config/bump_demo_sim.yaml, scripts/demo_bump_session.py; doc/consistency.md).
# SCENARIO=false_alarms (make false-alarms MINUTES=10): the consistency scene without a bump, the check armed for
# MINUTES of navigation, scripts/consistency_false_alarms.py counts the alarms (not part of CI).
set -uo pipefail
build_dir=$(realpath -m "${1:-build}")
devel_dir=$(realpath -m "${2:-$build_dir/devel}")
out="$build_dir/demo"
scenario="${SCENARIO:-default}"
session_args=()
case "$scenario" in
  default) session=demo_session.py; scene_arg=(); what="the session takes about two minutes" ;;
  robot) session=demo_robot_session.py; what="about 90 s: 15 hand-eye poses, then 35 s of robot sweep"
         scene_arg=(scene:="$(realpath "$(dirname "$0")/../config/robot_hand_eye_scene.yaml")"
                    sim_params:="$(realpath "$(dirname "$0")/../config/robot_demo_sim.yaml")") ;;
  motion) session=demo_motion_session.py; what="about 70 s: circles, a clock calibration, circles"
          scene_arg=(scene:="$(realpath "$(dirname "$0")/../config/motion_scene.yaml")" sim:=false) ;;
  us) session=demo_us_session.py; what="about 60 s: a probe calibration on a cross-wire, then a lesion"
      scene_arg=(scene:="$(realpath "$(dirname "$0")/../config/us_scene.yaml")" sim:=false) ;;
  bump) session=demo_bump_session.py; what="the session takes about two minutes"
        scene_arg=(scene:="$(realpath "$(dirname "$0")/../config/consistency_scene.yaml")"
                   sim_params:="$(realpath "$(dirname "$0")/../config/bump_demo_sim.yaml")") ;;
  false_alarms) session=consistency_false_alarms.py; what="about ${MINUTES:-10} minutes"
                session_args=(--minutes "${MINUTES:-10}")
                scene_arg=(scene:="$(realpath "$(dirname "$0")/../config/consistency_scene.yaml")") ;;
  *) echo "surgnav demo: unknown SCENARIO '$scenario' (default, robot, motion, us, bump or false_alarms)"; exit 2 ;;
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
/usr/bin/python3 "$(dirname "$0")/$session" --out "$out" "${session_args[@]}"
status=$?
[ $status -eq 0 ] || { echo "--- launch log (tail)"; tail -30 "$out/launch.log"; }
exit $status
