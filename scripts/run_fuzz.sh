#!/usr/bin/env bash
# make fuzz (doc/reliability.md, "Sanitizers and fuzzing"): builds the libFuzzer targets of test/fuzz with clang 14
# (-fsanitize=fuzzer,address,undefined) in build-fuzz/ (devel-fuzz/ beside it) and runs each for FUZZ_SECONDS.
#
#   scripts/run_fuzz.sh [target ...]        (default: fuzz_scene_config fuzz_calibration_file fuzz_conversions
#                                            fuzz_igtl_wire)
#
# The seeds in test/fuzz/corpus/<target>/ are copied into build-fuzz/corpus/<target>/ (kept between runs, so later
# runs start from what earlier ones found); new corpus entries are written there, never into the repository.
# Findings (crash-*, leak-*, timeout-*, oom-*: an input that crashed, tripped a sanitizer or an invariant of the
# target, leaked, ran longer than -timeout or used more than -rss_limit_mb) go to build-fuzz/findings/<target>/,
# emptied at the start of the target's run. One line per target:
#   fuzz <target>: <s> s, <n> executions (<n>/s), cov <edges> ft <features>, corpus <n> (+<new> new), <k> findings [files]
# then a total. Exit status 1 on any finding or build failure.
#
# Environment: FUZZ_SECONDS (60 per target), FUZZ_TIMEOUT (10 s per input), FUZZ_RSS_MB (2048), FUZZ_MAX_LEN
# (text targets 16384, conversions 4096), NICE (10), FUZZ_BUILD_JOBS (1), CLANG_VERSION (14).
set -uo pipefail
export PATH="/usr/bin:/bin:$PATH"   # Debian's python3 for catkin and the message generators, not pyenv's
repo=$(cd "$(dirname "$0")/.." && pwd)
cd "$repo" || exit 2
seconds=${FUZZ_SECONDS:-60}
timeout=${FUZZ_TIMEOUT:-10}
rss=${FUZZ_RSS_MB:-2048}
nice_level=${NICE:-10}
jobs=${FUZZ_BUILD_JOBS:-1}
clang=${CLANG_VERSION:-14}
build="$repo/build-fuzz"
devel="$repo/devel-fuzz"
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(fuzz_scene_config fuzz_calibration_file fuzz_conversions fuzz_igtl_wire)

for t in "${targets[@]}"; do
  [ -f "$repo/test/fuzz/$t.cpp" ] || { echo "run_fuzz.sh: no fuzz target '$t' (test/fuzz/$t.cpp)" >&2; exit 2; }
done
command -v "clang++-$clang" > /dev/null || { echo "run_fuzz.sh: clang++-$clang not found (apt-get install clang-$clang libclang-rt-$clang-dev)" >&2; exit 1; }

mkdir -p "$devel/lib/python3/dist-packages" "$build"
t0=$(date +%s)
if ! cmake -S "$repo" -B "$build" -DCMAKE_C_COMPILER="clang-$clang" -DCMAKE_CXX_COMPILER="clang++-$clang" \
    -DPYTHON_EXECUTABLE=/usr/bin/python3 -DPython3_EXECUTABLE=/usr/bin/python3 -DCATKIN_DEVEL_PREFIX="$devel" \
    -DCATKIN_ENABLE_TESTING=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSURGNAV_FUZZ=ON \
    -DSURGNAV_SANITIZE=address,undefined > "$build/configure.log" 2>&1; then
  cat "$build/configure.log"
  echo "fuzz: FAIL (configure)"
  exit 1
fi
if ! nice -n "$nice_level" cmake --build "$build" --target "${targets[@]}" -- -j"$jobs" > "$build/fuzz-build.log" 2>&1; then
  tail -n 60 "$build/fuzz-build.log"
  echo "fuzz: FAIL (build)"
  exit 1
fi
echo "fuzz: built ${targets[*]} in $(( $(date +%s) - t0 )) s (build-fuzz/)"

failed=0
total_execs=0
total_findings=0
for t in "${targets[@]}"; do
  corpus="$build/corpus/$t"
  findings="$build/findings/$t"
  log="$build/fuzz-$t.log"
  mkdir -p "$corpus"
  rm -rf "$findings"
  mkdir -p "$findings"
  # The repository's seeds (a copy: libFuzzer adds to the first corpus directory).
  if [ -d "$repo/test/fuzz/corpus/$t" ]; then cp -n "$repo/test/fuzz/corpus/$t"/* "$corpus"/ 2>/dev/null; fi
  before=$(find "$corpus" -type f | wc -l)
  max_len=${FUZZ_MAX_LEN:-$([ "$t" = fuzz_conversions ] && echo 4096 || echo 16384)}
  args=(-max_total_time="$seconds" -timeout="$timeout" -rss_limit_mb="$rss" -max_len="$max_len"
        -artifact_prefix="$findings/" -print_final_stats=1)
  case "$t" in  # the YAML dictionary helps the two text parsers only
    fuzz_scene_config|fuzz_calibration_file) [ -f "$repo/test/fuzz/yaml.dict" ] && args+=(-dict="$repo/test/fuzz/yaml.dict") ;;
  esac
  start=$(date +%s)
  # The fuzzers open no files of their own; run them from the build directory (crash files go to $findings).
  ( cd "$build" && ASAN_OPTIONS="detect_leaks=1:print_summary=1" UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1" \
      nice -n "$nice_level" "$build/fuzz/$t" "${args[@]}" "$corpus" ) > "$log" 2>&1
  rc=$?
  took=$(( $(date +%s) - start ))
  execs=$(sed -n 's/^stat::number_of_executed_units: *\([0-9]*\).*/\1/p' "$log" | tail -n 1)
  per_s=$(sed -n 's/^stat::average_exec_per_sec: *\([0-9]*\).*/\1/p' "$log" | tail -n 1)
  added=$(sed -n 's/^stat::new_units_added: *\([0-9]*\).*/\1/p' "$log" | tail -n 1)
  cov=$(grep -oE 'cov: [0-9]+ ft: [0-9]+' "$log" | tail -n 1)
  if [ -z "$execs" ]; then  # a crash ends the run before the final stats: the last status line has the count
    execs=$(grep -oE '^#[0-9]+' "$log" | tail -n 1 | tr -d '#')
  fi
  after=$(find "$corpus" -type f | wc -l)
  mapfile -t found < <(find "$findings" -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' \) | sort)
  verdict=PASS
  if [ ${#found[@]} -gt 0 ] || [ "$rc" -ne 0 ]; then
    verdict=FAIL
    failed=1
    echo "---- $log (finding) ----"
    grep -nE -B 2 -A 25 'FINDING|==ERROR|runtime error:|deadly signal|Timeout|out-of-memory|LeakSanitizer' "$log" | head -n 120
    echo "----"
  fi
  n_found=${#found[@]}
  [ "$verdict" = FAIL ] && [ "$n_found" -eq 0 ] && n_found=1   # a failure without an artifact (e.g. exit code)
  total_findings=$((total_findings + n_found))
  total_execs=$((total_execs + ${execs:-0}))
  names=""
  for f in "${found[@]}"; do names+=" ${f#$repo/}"; done
  echo "fuzz $t: $verdict ${took} s, ${execs:-0} executions (${per_s:-?}/s), ${cov:-cov: ?}, corpus $after (+$((after - before)) new, ${added:-0} units added), $n_found findings${names}"
done
echo "fuzz: ${#targets[@]} targets, $total_execs executions, $total_findings findings: $([ "$failed" -eq 0 ] && echo PASS || echo FAIL)"
exit "$failed"
