# surgnav: the README's commands.
#   make test   install what is missing, build (warnings are errors when CI=true), run every gtest and rostest
#   make demo   the same set-up, then the main job (make demo igtl=true: also serve 3D Slicer, doc/slicer.md;
#               make demo SCENARIO=robot: the robot-held ultrasound probe, doc/robot.md;
#               make demo SCENARIO=bump: a knocked patient reference caught by the consistency check,
#               doc/consistency.md)
#   make false-alarms   MINUTES (default 10) of navigation without a bump: the consistency check's false alarms
#   make bench  build and run the benchmarks, one line "ratio <name> <value>" per comparison
#   make mutants   the mutation check: deliberate bugs applied one at a time to a scratch copy of the core, each must
#               be killed by a test (scripts/run_mutants.py; about 15 minutes, not part of CI)
#   make soak   10 minutes of the load benchmark's load on surgnav_node: RSS and CPU over time (not in CI)
BUILD_DIR ?= $(CURDIR)/build
# python3 on PATH may be a pyenv build without the ROS modules: Debian's comes first.
export PATH := /usr/bin:/bin:$(PATH)
# The devel space sits beside build/, not inside it: rosrun ignores executables below <package>/build/.
DEVEL_DIR ?= $(if $(filter $(CURDIR)/build,$(BUILD_DIR)),$(CURDIR)/devel,$(BUILD_DIR)/devel)
JOBS ?= 2
# CI=true makes warnings errors. Without CI the cached setting is kept, so that `make bench` or `make demo` after a
# CI-style `make test` does not change a compile flag and rebuild everything (the configure step is idempotent).
WERROR_FLAG := $(if $(filter true,$(CI)),-DSURGNAV_WERROR=ON,)

.PHONY: test demo false-alarms bench soak real-data mutants deps configure build clean

deps:
	@bash scripts/install_deps.sh

configure: deps
	@# catkin caches the environment at configure time; the python message directory must exist by then,
	@# or python tests run through run_tests cannot import surgnav.msg on a fresh clone.
	@mkdir -p $(DEVEL_DIR)/lib/python3/dist-packages
	@cmake -S . -B $(BUILD_DIR) -DPYTHON_EXECUTABLE=/usr/bin/python3 -DPython3_EXECUTABLE=/usr/bin/python3 -DCATKIN_DEVEL_PREFIX=$(DEVEL_DIR) \
	  -DCMAKE_BUILD_TYPE=RelWithDebInfo $(WERROR_FLAG) -DCATKIN_ENABLE_TESTING=ON > $(BUILD_DIR)-configure.log 2>&1 \
	  || { cat $(BUILD_DIR)-configure.log; exit 1; }

build: configure
	@cmake --build $(BUILD_DIR) -- -j$(JOBS)

test: build
	@bash scripts/run_tests.sh $(BUILD_DIR) $(DEVEL_DIR)

igtl ?= false
SCENARIO ?= default
demo: build
	@IGTL=$(igtl) SCENARIO=$(SCENARIO) bash scripts/run_demo.sh $(BUILD_DIR) $(DEVEL_DIR)

# The consistency check's false-alarm rate (doc/consistency.md): long, not part of CI.
MINUTES ?= 10
false-alarms: build
	@SCENARIO=false_alarms MINUTES=$(MINUTES) bash scripts/run_demo.sh $(BUILD_DIR) $(DEVEL_DIR)

# The documented real-data run: PLUS landmark registration from a playback of the recording.
real-data: build
	@bash scripts/run_real_data.sh $(BUILD_DIR) $(DEVEL_DIR)

bench: configure
	@cmake --build $(BUILD_DIR) --target surgnav_benchmarks -- -j$(JOBS)
	@bash scripts/run_bench.sh $(BUILD_DIR) $(DEVEL_DIR)

# The mutation check (issue 25): a scratch copy under /tmp, never the working tree. ONLY=name,name runs a subset.
mutants: deps
	@/usr/bin/python3 scripts/run_mutants.py $(if $(ONLY),--only $(ONLY),)

# LOAD_DURATION=<s> changes the 600 s.
soak: configure
	@cmake --build $(BUILD_DIR) --target surgnav_benchmarks -- -j$(JOBS)
	@bash scripts/run_load_bench.sh --soak $(BUILD_DIR) $(DEVEL_DIR)

clean:
	rm -rf $(BUILD_DIR) $(DEVEL_DIR) $(BUILD_DIR)-configure.log

# ---------------------------------------------------------------------------------------------------
# Sanitizers and fuzzing (doc/reliability.md), each in build dirs of its own (build-asan/, build-tsan/,
# build-fuzz/ with devel-*/ beside them), never in build/:
#   make sanitize       ASan+UBSan: core, sim and ROS-unit tests; TSan: the frame-graph concurrency tests
#   make sanitize-core  ASan+UBSan core tests only (the CI-sized part)
#   make fuzz           the libFuzzer targets of test/fuzz (clang 14), FUZZ_SECONDS each (default 60)
FUZZ_SECONDS ?= 60
.PHONY: sanitize sanitize-core fuzz
sanitize: deps
	@bash scripts/run_sanitize.sh all

sanitize-core: deps
	@bash scripts/run_sanitize.sh core

fuzz:
	@bash scripts/install_deps.sh scripts/debian_packages_fuzz.txt
	@FUZZ_SECONDS=$(FUZZ_SECONDS) bash scripts/run_fuzz.sh
