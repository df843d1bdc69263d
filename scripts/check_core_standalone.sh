#!/usr/bin/env bash
# make test: the core is a plain CMake package (doc/architecture.md). Configures core/ on its own, outside
# catkin and with a clean environment (no ROS setup sourced), so a catkin or ROS dependency sneaking into
# core/CMakeLists.txt fails the suite. Configure only (the catkin build already compiles and tests the same
# sources); the full standalone build and ctest: `cmake -S core -B build-core && cmake --build build-core &&
# ctest --test-dir build-core`. Writes a JUnit result (one test case).
# Usage: check_core_standalone.sh <source_dir> <junit.xml>
set -uo pipefail
src=$(cd "$1" && pwd)
junit=$2
tmp=$(mktemp -d /tmp/surgnav_core_XXXXXX)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$(dirname "$junit")"
if env -i HOME="$tmp" PATH=/usr/bin:/bin cmake -S "$src/core" -B "$tmp/build" > "$tmp/configure.log" 2>&1; then
  status=ok
  body='  <testcase classname="core_standalone" name="configures_without_catkin"/>'
else
  status=fail
  msg=$(tail -15 "$tmp/configure.log" | sed -e 's/&/\&amp;/g' -e 's/</\&lt;/g' -e 's/>/\&gt;/g' -e 's/"/\&quot;/g')
  body="  <testcase classname=\"core_standalone\" name=\"configures_without_catkin\"><failure message=\"cmake -S core failed\">$msg</failure></testcase>"
fi
{
  echo '<?xml version="1.0" encoding="utf-8"?>'
  echo "<testsuite name=\"core_standalone\" tests=\"1\" failures=\"$([ $status = ok ] && echo 0 || echo 1)\">"
  echo "$body"
  echo '</testsuite>'
} > "$junit"
echo "check_core_standalone: $status"
[ $status = ok ]
