#!/usr/bin/env bash
# make test: the package works from an install space, as in a catkin workspace (`catkin_make install`).
# Installs the build into a temporary root (DESTDIR, so nothing outside it is touched), then, in a clean
# environment that knows neither the source tree nor the devel space, sources the install space's setup.bash,
# starts `roslaunch surgnav navigation.launch` on a free port and checks that the node runs from the install
# space and answers list_frames. Writes a JUnit result (one test case) so a failure counts in the summary.
# Usage: check_install.sh <build_dir> <junit.xml>
set -uo pipefail
build_dir=$(cd "$1" && pwd)
junit=$2
tmp=$(mktemp -d /tmp/surgnav_install_XXXXXX)
log="$tmp/check.log"
launch_pid=""
cleanup() {  # roslaunch runs in its own process group (setsid): stop the whole group (master, node, rosout)
  if [ -n "$launch_pid" ]; then
    kill -INT -- "-$launch_pid" 2>/dev/null
    for _ in $(seq 50); do kill -0 -- "-$launch_pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL -- "-$launch_pid" 2>/dev/null
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT

result() {  # result <ok|fail> <message>
  mkdir -p "$(dirname "$junit")"
  local msg
  msg=$(printf '%s' "$2" | sed -e 's/&/\&amp;/g' -e 's/</\&lt;/g' -e 's/>/\&gt;/g' -e 's/"/\&quot;/g')
  {
    echo '<?xml version="1.0" encoding="utf-8"?>'
    echo "<testsuite name=\"install_space\" tests=\"1\" failures=\"$([ "$1" = ok ] && echo 0 || echo 1)\">"
    if [ "$1" = ok ]; then
      echo '  <testcase classname="install_space" name="navigation_launch_from_install_space"/>'
    else
      echo "  <testcase classname=\"install_space\" name=\"navigation_launch_from_install_space\"><failure message=\"$msg\">$msg</failure></testcase>"
    fi
    echo '</testsuite>'
  } > "$junit"
  echo "check_install: $1: $2"
  [ "$1" = ok ]
}

if ! DESTDIR="$tmp/root" cmake --install "$build_dir" > "$tmp/install.log" 2>&1; then
  result fail "cmake --install failed: $(tail -5 "$tmp/install.log")"; exit 1
fi
prefix=$(grep -m1 '^CMAKE_INSTALL_PREFIX:' "$build_dir/CMakeCache.txt" | cut -d= -f2)
space="$tmp/root$prefix"
[ -f "$space/setup.bash" ] || { result fail "no setup.bash in the install space $space"; exit 1; }
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')

# A clean environment: only the system and the install space.
clean_env=(env -i HOME="$tmp" PATH=/usr/bin:/bin ROS_MASTER_URI="http://127.0.0.1:$port" ROS_HOME="$tmp/ros")
run() { "${clean_env[@]}" bash -c "source '$space/setup.bash' && $1"; }
found=$(run 'rospack find surgnav' 2>&1)
[ "$found" = "$space/share/surgnav" ] || { result fail "rospack finds surgnav at '$found', not in the install space"; exit 1; }
setsid "${clean_env[@]}" bash -c "source '$space/setup.bash' && exec roslaunch -p $port surgnav navigation.launch \
  calibration_file:=none" > "$log" 2>&1 &
launch_pid=$!
answer=""
for _ in $(seq 150); do
  answer=$(run 'timeout 5 rosservice call /surgnav/list_frames "{}"' 2>/dev/null) && [ -n "$answer" ] && break
  kill -0 "$launch_pid" 2>/dev/null || break
  sleep 0.2
done
if ! printf '%s' "$answer" | grep -q 'pointer_tip'; then
  result fail "the node from the install space did not answer list_frames: $(tail -15 "$log" | tr '\n' ' ')"; exit 1
fi
# The node roslaunch started is the installed binary (its command line starts with the install space's path).
node_pid=$(pgrep -f "^$space/lib/surgnav/surgnav_node " | head -1)
exe=$(readlink -f "/proc/$node_pid/exe" 2>/dev/null)
case "$exe" in
  "$space"/*) ;;
  *) result fail "no surgnav_node running from the install space ($(pgrep -af surgnav_node | head -2 | tr '\n' ' '))"; exit 1 ;;
esac
result ok "navigation.launch runs $exe from the install space and answers list_frames"
