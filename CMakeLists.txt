cmake_minimum_required(VERSION 3.10)
project(surgnav)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
option(SURGNAV_WERROR "Treat compiler warnings as errors (CI sets this)" OFF)
add_compile_options(-Wall -Wextra)
if(SURGNAV_WERROR)
  add_compile_options(-Werror)
endif()
# Sanitizer / fuzzing builds (make sanitize, make fuzz): flags for every target, off by default.
include(cmake/Sanitizers.cmake)

set(SURGNAV_ROS_COMPONENTS
  roscpp std_msgs std_srvs geometry_msgs sensor_msgs visualization_msgs diagnostic_msgs
  tf2 tf2_ros tf2_msgs tf2_eigen tf2_geometry_msgs rosbag message_generation)
find_package(catkin REQUIRED COMPONENTS ${SURGNAV_ROS_COMPONENTS})
find_package(Eigen3 REQUIRED)
find_package(yaml-cpp REQUIRED)
# Kinematic chains: urdfdom's parser (ROS-free; liburdf-dev's urdf/model.h is ROS and poisoned below) in the
# core; orocos KDL only as the reference in tests and benchmarks (kdl_parser is ROS: the KDL chain is built
# from the parsed joints).
find_package(urdfdom REQUIRED)
find_package(orocos_kdl REQUIRED)

# The python package surgnav (src/surgnav: the client, surgnav.client) beside the generated surgnav.msg and
# surgnav.srv (setup.py; catkin merges the two in the devel and install spaces). Before generate_messages.
catkin_python_setup()

# Messages and services: every file in msg/ and srv/ is part of the interface.
file(GLOB SURGNAV_MSG_FILES RELATIVE ${PROJECT_SOURCE_DIR}/msg CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/msg/*.msg)
file(GLOB SURGNAV_SRV_FILES RELATIVE ${PROJECT_SOURCE_DIR}/srv CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/srv/*.srv)
if(SURGNAV_MSG_FILES)
  add_message_files(FILES ${SURGNAV_MSG_FILES})
endif()
if(SURGNAV_SRV_FILES)
  add_service_files(FILES ${SURGNAV_SRV_FILES})
endif()
if(SURGNAV_MSG_FILES OR SURGNAV_SRV_FILES)
  generate_messages(DEPENDENCIES std_msgs geometry_msgs)
  set(SURGNAV_HAVE_MESSAGES TRUE)
endif()

catkin_package(
  INCLUDE_DIRS include core/include
  LIBRARIES surgnav_core surgnav_conversions surgnav_ros
  CATKIN_DEPENDS roscpp std_msgs std_srvs geometry_msgs sensor_msgs visualization_msgs diagnostic_msgs
                 tf2 tf2_ros tf2_msgs tf2_eigen tf2_geometry_msgs rosbag message_runtime
  DEPENDS EIGEN3 urdfdom)

# ---------------------------------------------------------------------------------------------------
# The libraries (doc/architecture.md):
#   surgnav_core         core/: ROS-free, a plain CMake package of its own (core/CMakeLists.txt)
#   surgnav_sim          the simulated tracker's scenario, ROS-free like the core but not part of it
#   surgnav_conversions  message <-> core conversions: the node, the simulator and the bridge link it
#   surgnav_ros          the node (subscribe -> convert -> session -> publish)
#   surgnav_igtl         the OpenIGTLink server (ROS-free) and its ROS bridge; links no node code
add_subdirectory(core)

file(GLOB SURGNAV_SIM_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/sim/*.cpp)
add_library(surgnav_sim ${SURGNAV_SIM_SOURCES})
target_include_directories(surgnav_sim BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR})
target_include_directories(surgnav_sim PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(surgnav_sim PUBLIC surgnav_core)
set_target_properties(surgnav_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)

# ROS code: catkin headers as system headers, so their warnings cannot fail -Werror.
file(GLOB SURGNAV_CONVERSIONS_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/conversions/*.cpp)
add_library(surgnav_conversions ${SURGNAV_CONVERSIONS_SOURCES})
target_include_directories(surgnav_conversions PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_include_directories(surgnav_conversions SYSTEM PUBLIC ${catkin_INCLUDE_DIRS})
target_link_libraries(surgnav_conversions PUBLIC surgnav_core ${catkin_LIBRARIES})
add_dependencies(surgnav_conversions ${PROJECT_NAME}_generate_messages_cpp)

file(GLOB SURGNAV_ROS_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/ros/*.cpp)
add_library(surgnav_ros ${SURGNAV_ROS_SOURCES})
target_link_libraries(surgnav_ros PUBLIC surgnav_conversions)

# surgnav_igtl: the OpenIGTLink server for 3D Slicer (igtl_server.cpp: OpenIGTLink and the standard library
# only, compiled against the ROS poison headers) and its ROS glue (igtl_bridge.cpp), doc/slicer.md.
# libopenigtlink-dev (1.11) installs a config file that sets variables only (no imported target); its
# UseOpenIGTLink.cmake re-imports the library's own compiler flags and is not used.
find_package(OpenIGTLink REQUIRED NO_MODULE)
find_library(SURGNAV_OPENIGTLINK_LIBRARY NAMES ${OpenIGTLink_LIBRARIES} HINTS ${OpenIGTLink_LIBRARY_DIRS})
if(NOT SURGNAV_OPENIGTLINK_LIBRARY)
  message(FATAL_ERROR "OpenIGTLink ${OpenIGTLink_VERSION_MAJOR}.${OpenIGTLink_VERSION_MINOR}: library "
                      "'${OpenIGTLink_LIBRARIES}' not found in ${OpenIGTLink_LIBRARY_DIRS} (apt-get install libopenigtlink-dev)")
endif()
file(GLOB SURGNAV_IGTL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/igtl/*.cpp)
add_library(surgnav_igtl ${SURGNAV_IGTL_SOURCES})
target_include_directories(surgnav_igtl SYSTEM PUBLIC ${OpenIGTLink_INCLUDE_DIRS})
target_link_libraries(surgnav_igtl PUBLIC surgnav_conversions ${SURGNAV_OPENIGTLINK_LIBRARY} pthread)
# Everything but the bridge's ROS glue is ROS-free: compiled against the poison headers.
set_source_files_properties(${PROJECT_SOURCE_DIR}/src/igtl/igtl_server.cpp ${PROJECT_SOURCE_DIR}/src/igtl/igtl_wire.cpp
  ${PROJECT_SOURCE_DIR}/src/igtl/igtl_socket.cpp PROPERTIES
  INCLUDE_DIRECTORIES ${SURGNAV_ROS_POISON_DIR})

# Every src/*.cpp is an executable of the same name; each links only what it uses.
file(GLOB SURGNAV_EXECUTABLE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp)
foreach(source ${SURGNAV_EXECUTABLE_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  if(name STREQUAL "surgnav_igtl_bridge")
    target_link_libraries(${name} surgnav_igtl)
  elseif(name STREQUAL "surgnav_sim_tracker")
    target_link_libraries(${name} surgnav_conversions surgnav_sim)
  elseif(name STREQUAL "surgnav_example")
    target_link_libraries(${name} surgnav_core)
  else()
    target_link_libraries(${name} surgnav_ros)
  endif()
endforeach()

# ---------------------------------------------------------------------------------------------------
# Tests: core/test/*.cpp is one gtest binary without ROS (same poison rule as the core);
# test/ros/*.test are rostests, each with the gtest source of the same name (when there is one).
if(CATKIN_ENABLE_TESTING)
  # SURGNAV_CORE_TEST_PATTERN narrows the core test binary to some files while developing (default: all).
  set(SURGNAV_CORE_TEST_PATTERN "*.cpp" CACHE STRING "glob of core/test files in surgnav_core_tests")
  file(GLOB SURGNAV_CORE_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/core/test/${SURGNAV_CORE_TEST_PATTERN})
  list(APPEND SURGNAV_CORE_TEST_SOURCES ${PROJECT_SOURCE_DIR}/core/test/main.cpp)
  list(REMOVE_DUPLICATES SURGNAV_CORE_TEST_SOURCES)
  catkin_add_gtest(surgnav_core_tests ${SURGNAV_CORE_TEST_SOURCES}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  target_include_directories(surgnav_core_tests BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR})
  target_compile_definitions(surgnav_core_tests PRIVATE
    SURGNAV_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SURGNAV_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data/real")
  target_include_directories(surgnav_core_tests SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(surgnav_core_tests surgnav_core ${orocos_kdl_LIBRARIES})

  # test/sim/*.cpp: the simulator's scenario, without ROS.
  file(GLOB SURGNAV_SIM_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/sim/*.cpp)
  catkin_add_gtest(surgnav_sim_tests ${SURGNAV_SIM_TEST_SOURCES} ${PROJECT_SOURCE_DIR}/core/test/main.cpp
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  target_include_directories(surgnav_sim_tests BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR})
  target_compile_definitions(surgnav_sim_tests PRIVATE SURGNAV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(surgnav_sim_tests surgnav_sim)

  # test/ros_unit/*.cpp: one gtest binary for the ROS layer that needs no master (message conversions).
  file(GLOB SURGNAV_ROS_UNIT_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/ros_unit/*.cpp)
  if(SURGNAV_ROS_UNIT_TEST_SOURCES AND TARGET surgnav_ros)
    catkin_add_gtest(surgnav_ros_unit_tests ${SURGNAV_ROS_UNIT_TEST_SOURCES} ${PROJECT_SOURCE_DIR}/core/test/main.cpp
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    target_include_directories(surgnav_ros_unit_tests SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
    target_link_libraries(surgnav_ros_unit_tests surgnav_conversions)
  endif()

  # test/igtl/*.cpp: one gtest binary for the OpenIGTLink server, no ROS master (and no ROS header: poison).
  file(GLOB SURGNAV_IGTL_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/igtl/*.cpp)
  if(SURGNAV_IGTL_TEST_SOURCES)
    catkin_add_gtest(surgnav_igtl_tests ${SURGNAV_IGTL_TEST_SOURCES} ${PROJECT_SOURCE_DIR}/core/test/main.cpp
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    target_include_directories(surgnav_igtl_tests BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR})
    target_link_libraries(surgnav_igtl_tests surgnav_igtl)
  endif()

  find_package(rostest REQUIRED)
  file(GLOB SURGNAV_ROSTESTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/ros/*.test)
  foreach(launch_file ${SURGNAV_ROSTESTS})
    get_filename_component(name ${launch_file} NAME_WE)
    if(EXISTS ${PROJECT_SOURCE_DIR}/test/ros/${name}.cpp)
      # A long test may continue in <name>_<part>.cpp files (one binary, one master).
      file(GLOB parts CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/ros/${name}_*.cpp)
      add_rostest_gtest(${name} test/ros/${name}.test test/ros/${name}.cpp ${parts})
      target_include_directories(${name} SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
      target_link_libraries(${name} surgnav_ros ${catkin_LIBRARIES})
      if(name MATCHES "^igtl_")
        target_link_libraries(${name} surgnav_igtl)
      endif()
      target_compile_definitions(${name} PRIVATE SURGNAV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    else()
      add_rostest(test/ros/${name}.test)
    endif()
  endforeach()
endif()

# ---------------------------------------------------------------------------------------------------
# Benchmarks: bench/*.cpp, each a Google Benchmark binary (built by `make bench`, not by `make test`).
find_package(benchmark QUIET)
if(benchmark_FOUND)
  file(GLOB SURGNAV_BENCH_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bench/*.cpp)
  add_custom_target(surgnav_benchmarks)
  foreach(source ${SURGNAV_BENCH_SOURCES})
    get_filename_component(name ${source} NAME_WE)
    add_executable(${name} EXCLUDE_FROM_ALL ${source})
    target_include_directories(${name} SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
    if(TARGET surgnav_ros)
      target_link_libraries(${name} surgnav_ros ${catkin_LIBRARIES} benchmark::benchmark)
    else()
      target_link_libraries(${name} surgnav_core ${catkin_LIBRARIES} benchmark::benchmark)
    endif()
    target_include_directories(${name} SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
    target_link_libraries(${name} ${orocos_kdl_LIBRARIES})
    target_compile_definitions(${name} PRIVATE SURGNAV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
    add_dependencies(surgnav_benchmarks ${name})
  endforeach()
  # The ROS benchmarks (scripts/run_bench.sh, run_load_bench.sh) run the node itself.
  add_dependencies(surgnav_benchmarks surgnav_node)
endif()

# ---------------------------------------------------------------------------------------------------
# Sanitizer builds (cmake/Sanitizers.cmake): their optimisation level also for surgnav_core (its -O3 comes later on
# the command line than the directory options); libFuzzer targets (make fuzz; -DSURGNAV_FUZZ=ON with clang): test/fuzz/.
if(SURGNAV_SANITIZE)
  target_compile_options(surgnav_core PRIVATE ${SURGNAV_SANITIZE_OPTIONS})
endif()
if(SURGNAV_FUZZ)
  add_subdirectory(test/fuzz)
endif()

# ---------------------------------------------------------------------------------------------------
# Install space (a catkin workspace's `catkin_make install` / `catkin build` with install): libraries,
# executables, the user-facing python tools, headers, launch files, scenes and docs. Messages and services are
# installed by generate_messages. scripts/check_install.sh (run by make test) starts navigation.launch from it.
install(TARGETS surgnav_core surgnav_sim surgnav_conversions surgnav_ros surgnav_igtl
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_GLOBAL_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_GLOBAL_BIN_DESTINATION})
foreach(source ${SURGNAV_EXECUTABLE_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  install(TARGETS ${name} RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endforeach()
catkin_install_python(PROGRAMS
  scripts/convert_real_data.py scripts/demo_session.py scripts/demo_robot_session.py scripts/plus_landmark_registration.py
  scripts/igtl_latency_client.py scripts/demo_bump_session.py scripts/consistency_false_alarms.py
  scripts/demo_motion_session.py scripts/demo_us_session.py
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
# Modules the demo and consistency scripts import from beside them (not programs).
install(FILES scripts/demo_common.py scripts/consistency_figures.py scripts/sim_devices.py DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY include/${PROJECT_NAME}/ core/include/${PROJECT_NAME}/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
install(DIRECTORY launch config doc DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
