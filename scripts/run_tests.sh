#!/usr/bin/env bash
# Builds the test targets, runs every gtest and rostest through catkin's run_tests, and prints the closing
# summary "N passed, N failed" from the JUnit results. Exits non-zero on any failure or when no test ran.
set -uo pipefail
build_dir=${1:-build}
devel_dir=${2:-$build_dir/devel}
results="$build_dir/test_results"
rm -rf "$results"
# shellcheck disable=SC1091
set +u; source "$devel_dir/setup.bash"; set -u
cmake --build "$build_dir" --target tests -- -j"${JOBS:-2}" || { echo "0 passed, 1 failed (test build)"; exit 1; }
cmake --build "$build_dir" --target run_tests -- -j1
# After run_tests, which empties the results directory first (catkin's clean_test_results): everything the tests
# and scripts use must come from the install list (a used machine hides gaps), one more test result
# (check_deps.xml), so a gap fails make test naming the module and the package; and the package from an install
# space, as a catkin workspace installs it (check_install.sh, install_space.xml).
/usr/bin/python3 "$(dirname "$0")/check_deps.py" "$(dirname "$0")/.." "$devel_dir" --build "$build_dir" \
  --junit "$results/surgnav/check_deps.xml" || true
bash "$(dirname "$0")/check_install.sh" "$build_dir" "$results/surgnav/install_space.xml" || true
/usr/bin/python3 "$(dirname "$0")/../test/python/test_sim_devices.py" --junit "$results/surgnav/sim_devices.xml" || true
bash "$(dirname "$0")/check_core_standalone.sh" "$(dirname "$0")/.." "$results/surgnav/core_standalone.xml" || true
# A check that died without writing its result counts as failed, not as absent.
for check in check_deps install_space core_standalone sim_devices; do
  [ -f "$results/surgnav/$check.xml" ] || printf '<testsuite name="%s" tests="1"><testcase classname="%s" name="ran"><failure message="no result written"/></testcase></testsuite>\n' \
    "$check" "$check" > "$results/surgnav/$check.xml"
done
/usr/bin/python3 "$(dirname "$0")/test_summary.py" "$results"
