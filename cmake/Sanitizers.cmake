# Sanitizer and fuzzing builds (doc/reliability.md, "Sanitizers and fuzzing"). Included right after project(),
# before find_package(catkin), so that every target of the project (the libraries, the tests, and the gtest
# library catkin builds from source) is compiled with the same flags. The flags are directory compile/link
# options, not CMAKE_CXX_FLAGS, so the configure-time checks of catkin and the find modules (try_compile) run
# without them, and the ROS poison rule (core/cmake/RosPoison.cmake, include directories only) is unchanged.
#
#   -DSURGNAV_SANITIZE=address,undefined   ASan + UBSan (any -fsanitize= list; UBSan reports are fatal)
#   -DSURGNAV_SANITIZE=thread              TSan
#   -DSURGNAV_FUZZ=ON                      libFuzzer targets of test/fuzz (clang only; implies address,undefined
#                                          when SURGNAV_SANITIZE is empty): every target gets
#                                          -fsanitize=fuzzer-no-link (coverage), the fuzzers link -fsanitize=fuzzer
# Use a build directory of its own for each (build-asan/, build-tsan/, build-fuzz/), never the normal build/.
set(SURGNAV_SANITIZE "" CACHE STRING "Sanitizers for every target, as for -fsanitize= (address,undefined | thread)")
option(SURGNAV_FUZZ "Build the libFuzzer targets in test/fuzz (clang)" OFF)
# Sanitizer builds compile at -O1 with line tables only and with assertions on: about 2.7x faster to compile than
# RelWithDebInfo's -O2 -g under ASan (the CI budget), symbolised reports still name file and line, and assert() /
# eigen_assert() checks (indices, sizes, aliasing) run. Appended after the build type's flags, so they win;
# surgnav_core's own -O3 is overridden at the end of CMakeLists.txt.
set(SURGNAV_SANITIZE_OPTIONS "-O1;-g1;-UNDEBUG" CACHE STRING "Optimisation and debug flags of sanitizer builds")

if(SURGNAV_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SURGNAV_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++-14 "
                        "-DCMAKE_C_COMPILER=clang-14")
  endif()
  if(NOT SURGNAV_SANITIZE)
    set(SURGNAV_SANITIZE "address,undefined" CACHE STRING "" FORCE)
  endif()
endif()

if(SURGNAV_SANITIZE)
  if(SURGNAV_SANITIZE MATCHES "thread" AND SURGNAV_SANITIZE MATCHES "address")
    message(FATAL_ERROR "SURGNAV_SANITIZE='${SURGNAV_SANITIZE}': thread and address cannot be combined")
  endif()
  set(SURGNAV_SANITIZE_FLAGS -fsanitize=${SURGNAV_SANITIZE} -fno-omit-frame-pointer)
  if(SURGNAV_SANITIZE MATCHES "undefined")
    # Every UBSan report aborts the test (an error, not a log line that scrolls past).
    list(APPEND SURGNAV_SANITIZE_FLAGS -fno-sanitize-recover=undefined)
  endif()
  add_compile_options(${SURGNAV_SANITIZE_FLAGS} ${SURGNAV_SANITIZE_OPTIONS})
  add_link_options(-fsanitize=${SURGNAV_SANITIZE})
  if(SURGNAV_FUZZ)
    add_compile_options(-fsanitize=fuzzer-no-link)
  endif()
  message(STATUS "surgnav: sanitizers ${SURGNAV_SANITIZE} (compile: ${SURGNAV_SANITIZE_FLAGS} ${SURGNAV_SANITIZE_OPTIONS})")
endif()
