#!/usr/bin/env bash
# The documented real-data run (`make real-data`): converts the PLUS recording to a bag, plays it under
# use_sim_time into surgnav_node (config/plus_scene.yaml), and registers the phantom's landmarks with points
# the node collects from the stylus stream. Everything started here is stopped on exit.
set -uo pipefail
build_dir=$(realpath -m "${1:-build}")
devel_dir=$(realpath -m "${2:-$build_dir/devel}")
data=${SURGNAV_DATA:-$(cd "$(dirname "$0")/.." && pwd)/../shared/data/real}
out="$build_dir/real_data"
mkdir -p "$out"
set +u; source "$devel_dir/setup.bash"; set -u
here=$(dirname "$0")
/usr/bin/python3 "$here/convert_real_data.py" plus "$data/plus_landmarks/EightLandmarkPointsTrackedForPhantomRegistration.igs.mha" "$out/plus_landmarks.bag" || exit 1
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI="http://127.0.0.1:$port" ROS_HOSTNAME=127.0.0.1 ROS_LOG_DIR="$out/ros_log"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null; done; sleep 1; for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done; }
trap cleanup EXIT
roscore -p "$port" > "$out/roscore.log" 2>&1 & pids+=($!)
for _ in $(seq 50); do rosparam list >/dev/null 2>&1 && break; sleep 0.2; done
roslaunch surgnav playback.launch bag:="$out/plus_landmarks.bag" scene:="$(rospack find surgnav)/config/plus_scene.yaml" \
  start_delay:=3 > "$out/launch.log" 2>&1 & pids+=($!)
/usr/bin/python3 "$here/plus_landmark_registration.py" \
  --config "$data/plus_landmarks/PlusDeviceSet_fCal_Sim_RecordPhantomLandmarks.xml" \
  --derived "$data/plus_landmarks/landmark_point_pairs_derived.csv"
status=$?
[ $status -eq 0 ] || { echo "--- launch log (tail)"; tail -20 "$out/launch.log"; }
exit $status
