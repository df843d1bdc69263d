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
# Everything the tests and scripts use must come from the install list (a used machine hides gaps): the check
# is one more test result (check_deps.xml), so a gap fails make test naming the module and the package.
/usr/bin/python3 "$(dirname "$0")/check_deps.py" "$(dirname "$0")/.." "$devel_dir" --build "$build_dir" \
  --junit "$results/surgnav/check_deps.xml" || true
# The package from an install space, as a catkin workspace installs it (check_install.sh, one more result).
bash "$(dirname "$0")/check_install.sh" "$build_dir" "$results/surgnav/install_space.xml" || true
cmake --build "$build_dir" --target run_tests -- -j1
/usr/bin/python3 "$(dirname "$0")/test_summary.py" "$results"
