# libFuzzer targets (make fuzz, scripts/run_fuzz.sh, doc/reliability.md): configured with clang and
# -DSURGNAV_FUZZ=ON (cmake/Sanitizers.cmake compiles every target with -fsanitize=fuzzer-no-link,address,undefined);
# each fuzzer links libFuzzer's main. Built into <build>/fuzz/, never part of `all`.
add_custom_target(surgnav_fuzzers)

foreach(name fuzz_scene_config fuzz_calibration_file)
  add_executable(${name} EXCLUDE_FROM_ALL ${name}.cpp)
  # ROS-free like the core they fuzz.
  target_include_directories(${name} BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR})
  target_link_libraries(${name} surgnav_core)
  list(APPEND SURGNAV_FUZZERS ${name})
endforeach()

# The OpenIGTLink wire decoder the server applies to clients' bytes: its one source file (standard library only).
add_executable(fuzz_igtl_wire EXCLUDE_FROM_ALL fuzz_igtl_wire.cpp ${PROJECT_SOURCE_DIR}/src/igtl/igtl_wire.cpp)
target_include_directories(fuzz_igtl_wire BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR} ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(fuzz_igtl_wire surgnav_core)  # fuzz_common.h's error types
list(APPEND SURGNAV_FUZZERS fuzz_igtl_wire)

if(TARGET surgnav_ros)
  add_executable(fuzz_conversions EXCLUDE_FROM_ALL fuzz_conversions.cpp)
  target_include_directories(fuzz_conversions SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
  target_link_libraries(fuzz_conversions surgnav_ros)
  list(APPEND SURGNAV_FUZZERS fuzz_conversions)
endif()

foreach(name ${SURGNAV_FUZZERS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  add_dependencies(surgnav_fuzzers ${name})
endforeach()
