#!/usr/bin/env bash
# Installs the Debian packages surgnav needs (skipping what is already there). Run as root.
set -euo pipefail
packages=(
  build-essential cmake catkin
  ros-core-dev libtf2-ros-dev libtf2-eigen-dev libtf2-geometry-msgs-dev librostest-dev python3-rostest
  librosbag-dev python3-rosbag ros-geometry-msgs python3-geometry-msgs libvisualization-msgs-dev
  libdiagnostic-msgs-dev libstd-srvs-dev libeigen3-dev libyaml-cpp-dev libopenigtlink-dev
  libgtest-dev googletest libbenchmark-dev python3-matplotlib python3-numpy python3-yaml
  rosbash python3-rospy python3-rospkg python3-std-msgs python3-std-srvs python3-diagnostic-msgs
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "surgnav: all ${#packages[@]} Debian packages already installed"
  exit 0
fi
echo "surgnav: installing ${missing[*]}"
SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
