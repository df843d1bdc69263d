#!/usr/bin/env bash
# make sanitize / make sanitize-core (doc/reliability.md, "Sanitizers and fuzzing").
#
#   scripts/run_sanitize.sh [all|core]
#
# all:  AddressSanitizer + UndefinedBehaviorSanitizer (build-asan/, devel-asan/): surgnav_core_tests,
#       surgnav_sim_tests, surgnav_ros_unit_tests (no ROS master); then ThreadSanitizer (build-tsan/, devel-tsan/):
#       the frame-graph concurrency tests of surgnav_core_tests.
# core: the ASan + UBSan surgnav_core_tests only (the CI-sized part).
#
# Each configuration has its own build and devel directories beside the normal build/ (never inside it), and only
# the test targets are built (nice -n $NICE, -j$SANITIZE_JOBS, default 1: the machine is shared). One summary line
# per run:
#   sanitize <config> <test binary>: PASS|FAIL <n> tests passed, <n> failed, <n> sanitizer reports (build <s> s, run <s> s)
# and a last line with the totals. Exit status 1 on any sanitizer report, test failure or build failure. The full
# output of each run is in <build dir>/sanitize-<binary>.log.
#
# Environment: SANITIZE_JOBS (1), SANITIZE_TEST_SHARDS (1: the tests of a binary as N parallel gtest shards), NICE (10), CXX_COMPILER (g++; the sanitizer runtime is GCC's libasan/libtsan),
# SANITIZE_BUILD_TYPE (RelWithDebInfo), SANITIZE_WERROR (OFF; CI=true turns it ON as make test does).
set -uo pipefail
export PATH="/usr/bin:/bin:$PATH"   # Debian's python3 for catkin and the message generators, not pyenv's
mode=${1:-all}
case "$mode" in all|core) ;; *) echo "usage: $0 [all|core]" >&2; exit 2 ;; esac
repo=$(cd "$(dirname "$0")/.." && pwd)
cd "$repo" || exit 2
jobs=${SANITIZE_JOBS:-1}
nice_level=${NICE:-10}
build_type=${SANITIZE_BUILD_TYPE:-RelWithDebInfo}
werror=${SANITIZE_WERROR:-$([ "${CI:-}" = true ] && echo ON || echo OFF)}
cxx=${CXX_COMPILER:-g++}
cc=${C_COMPILER:-$([ "$cxx" = g++ ] && echo gcc || echo "${cxx/++/}")}

# Sanitizer run-time options: every report is an error; leaks are checked at exit (LeakSanitizer).
asan_options="detect_leaks=1:halt_on_error=1:abort_on_error=0:check_initialization_order=1:strict_init_order=1"
asan_options+=":strict_string_checks=1:print_summary=1"
ubsan_options="print_stacktrace=1:halt_on_error=1:print_summary=1"
lsan_options="print_suppressions=0"
tsan_options="halt_on_error=0:second_deadlock_stack=1:history_size=4:print_summary=1"

failed=0
summaries=()
total_reports=0
total_failed_tests=0

# configure <config> <sanitizers>: build-<config>/ with devel-<config>/ beside it.
configure() {
  local config=$1 sanitizers=$2
  local build="$repo/build-$config" devel="$repo/devel-$config"
  # catkin caches the environment at configure time: the python message directory must exist first (Makefile).
  mkdir -p "$devel/lib/python3/dist-packages" "$build"
  if ! cmake -S "$repo" -B "$build" -DCMAKE_C_COMPILER="$cc" -DCMAKE_CXX_COMPILER="$cxx" \
      -DPYTHON_EXECUTABLE=/usr/bin/python3 -DPython3_EXECUTABLE=/usr/bin/python3 -DCATKIN_DEVEL_PREFIX="$devel" \
      -DCATKIN_ENABLE_TESTING=ON -DCMAKE_BUILD_TYPE="$build_type" -DSURGNAV_WERROR="$werror" \
      -DSURGNAV_SANITIZE="$sanitizers" > "$build/configure.log" 2>&1; then
    cat "$build/configure.log"
    return 1
  fi
}

# build <config> <targets...>: prints the seconds it took in $build_seconds.
build_seconds=0
build() {
  local config=$1; shift
  local t0; t0=$(date +%s)
  if ! nice -n "$nice_level" cmake --build "$repo/build-$config" --target "$@" -- -j"$jobs" \
      > "$repo/build-$config/sanitize-build.log" 2>&1; then
    tail -n 60 "$repo/build-$config/sanitize-build.log"
    build_seconds=$(( $(date +%s) - t0 ))
    return 1
  fi
  build_seconds=$(( $(date +%s) - t0 ))
}

# run <config> <label> <binary> [gtest args...]: one summary line.
run() {
  local config=$1 label=$2 binary=$3; shift 3
  local exe="$repo/devel-$config/lib/surgnav/$binary" log="$repo/build-$config/sanitize-$binary.log"
  local t0 rc run_seconds passed failed_tests reports
  t0=$(date +%s)
  # The tests run from the source directory (catkin_add_gtest WORKING_DIRECTORY), like make test; with
  # SANITIZE_TEST_SHARDS=N as N gtest shards in parallel (one log each, concatenated).
  local shards=${SANITIZE_TEST_SHARDS:-1} i pids=() shard_rc
  for ((i = 0; i < shards; i++)); do
    ( set +u; source "$repo/devel-$config/setup.bash"; set -u
      export GTEST_TOTAL_SHARDS=$shards GTEST_SHARD_INDEX=$i
      ASAN_OPTIONS="$asan_options" UBSAN_OPTIONS="$ubsan_options" LSAN_OPTIONS="$lsan_options" \
        TSAN_OPTIONS="$tsan_options" exec "$exe" --gtest_color=no "$@" ) > "$log.$i" 2>&1 &
    pids+=($!)
  done
  rc=0
  for i in "${!pids[@]}"; do
    wait "${pids[$i]}"; shard_rc=$?
    [ "$shard_rc" -ne 0 ] && rc=$shard_rc
  done
  run_seconds=$(( $(date +%s) - t0 ))
  passed=0; failed_tests=0
  : > "$log"
  for ((i = 0; i < shards; i++)); do
    local p f
    p=$(sed -n 's/^\[  PASSED  \] \([0-9]*\) tests\{0,1\}\..*/\1/p' "$log.$i" | tail -n 1)
    f=$(sed -n 's/^\[  FAILED  \] \([0-9]*\) tests\{0,1\}, listed below:.*/\1/p' "$log.$i" | tail -n 1)
    passed=$((passed + ${p:-0})); failed_tests=$((failed_tests + ${f:-0}))
    cat "$log.$i" >> "$log" && rm -f "$log.$i"
  done
  # One SUMMARY line per report (ASan, LSan, TSan, UBSan with print_summary); a UBSan "runtime error" without
  # one (should not happen with halt_on_error) still counts.
  reports=$(grep -cE '^SUMMARY: [A-Za-z]*Sanitizer' "$log")
  if [ "$reports" -eq 0 ] && grep -qE 'runtime error:|ERROR: [A-Za-z]*Sanitizer|WARNING: ThreadSanitizer' "$log"; then
    reports=1
  fi
  local verdict=PASS
  if [ "$rc" -ne 0 ] || [ "$reports" -ne 0 ] || [ "$failed_tests" -ne 0 ] || [ "$passed" -eq 0 ]; then
    verdict=FAIL
    failed=1
    # A crash ends the binary before gtest's totals: the test that was running counts as failed.
    if [ "$failed_tests" -eq 0 ]; then failed_tests=1; fi
    echo "---- $log (sanitizer reports and failures) ----"
    grep -nE -A 12 '^==[0-9]+==ERROR|runtime error:|WARNING: ThreadSanitizer|^\[  FAILED  \]' "$log" | head -n 150
    echo "----"
  fi
  total_reports=$((total_reports + reports))
  total_failed_tests=$((total_failed_tests + failed_tests))
  local line="sanitize $label $binary: $verdict $passed tests passed, $failed_tests failed, $reports sanitizer reports (build ${build_seconds} s, run ${run_seconds} s, exit $rc)"
  echo "$line"
  summaries+=("$line")
}

# A failed configure or build is a failed run for every binary it would have produced.
build_failed() {
  local label=$1; shift
  failed=1
  for b in "$@"; do
    local line="sanitize $label $b: FAIL build failed (build ${build_seconds} s; log build-${label%%+*}/sanitize-build.log)"
    echo "$line"
    summaries+=("$line")
  done
}

t_start=$(date +%s)

# ---- AddressSanitizer + UndefinedBehaviorSanitizer ----
asan_targets=(surgnav_core_tests)
[ "$mode" = all ] && asan_targets+=(surgnav_sim_tests surgnav_ros_unit_tests)
echo "sanitize: ASan+UBSan build of ${asan_targets[*]} in build-asan/ (-j$jobs, nice $nice_level)"
t_asan=$(date +%s)
if configure asan address,undefined && build asan "${asan_targets[@]}"; then
  # Per-binary build time: the first run line carries the whole build (the libraries are shared).
  for b in "${asan_targets[@]}"; do
    run asan asan+ubsan "$b"
    build_seconds=0
  done
else
  build_failed asan+ubsan "${asan_targets[@]}"
fi
asan_seconds=$(( $(date +%s) - t_asan ))
echo "sanitize: ASan+UBSan part took ${asan_seconds} s (configure + build + run)"

# ---- ThreadSanitizer: the concurrency tests ----
if [ "$mode" = all ]; then
  echo "sanitize: TSan build of surgnav_core_tests in build-tsan/ (-j$jobs, nice $nice_level)"
  t_tsan=$(date +%s)
  if configure tsan thread && build tsan surgnav_core_tests; then
    run tsan tsan surgnav_core_tests --gtest_filter='FrameGraphConcurrency.*:CalibrationStore.Concurrent*'
  else
    build_failed tsan surgnav_core_tests
  fi
  echo "sanitize: TSan part took $(( $(date +%s) - t_tsan )) s (configure + build + run)"
fi

echo "sanitize $mode: ${#summaries[@]} runs, $total_failed_tests failed tests, $total_reports sanitizer reports," \
     "$(( $(date +%s) - t_start )) s in total: $([ "$failed" -eq 0 ] && echo PASS || echo FAIL)"
exit "$failed"
