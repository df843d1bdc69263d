# surgnav_core: the ROS-free navigation core (frames with uncertainty, estimators, the frame graph, the navigation
# session), a plain CMake package. It builds on its own, without catkin or ROS:
#   cmake -S core -B build-core && cmake --build build-core && ctest --test-dir build-core
#   cmake --install build-core --prefix /opt/surgnav    # then find_package(surgnav_core) -> surgnav::core
# The catkin package at the repository root adds it with add_subdirectory() and builds its tests through catkin.
cmake_minimum_required(VERSION 3.10)
project(surgnav_core VERSION 0.3.0 LANGUAGES CXX)

if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  set(SURGNAV_CORE_STANDALONE ON)
  set(CMAKE_CXX_STANDARD 17)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE RelWithDebInfo)
  endif()
  option(SURGNAV_WERROR "Treat compiler warnings as errors" OFF)
  add_compile_options(-Wall -Wextra)
  if(SURGNAV_WERROR)
    add_compile_options(-Werror)
  endif()
else()
  set(SURGNAV_CORE_STANDALONE OFF)
endif()

find_package(Eigen3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(urdfdom REQUIRED)
find_package(Threads REQUIRED)

# ROS-free by build rule: ROS lives in /usr/include on these machines, so a directory of "poison" headers that
# shadow every ROS header (each one an #error) is searched first; an #include <ros/...> in the core fails.
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/RosPoison.cmake)
surgnav_make_ros_poison(${CMAKE_BINARY_DIR}/ros_poison SURGNAV_ROS_POISON_DIR)
set(SURGNAV_ROS_POISON_DIR ${SURGNAV_ROS_POISON_DIR} PARENT_SCOPE)

file(GLOB SURGNAV_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(surgnav_core ${SURGNAV_CORE_SOURCES})
add_library(surgnav::core ALIAS surgnav_core)
target_include_directories(surgnav_core BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR})
target_include_directories(surgnav_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                               $<INSTALL_INTERFACE:include>)
target_include_directories(surgnav_core SYSTEM PUBLIC ${YAML_CPP_INCLUDE_DIR})
target_link_libraries(surgnav_core PUBLIC Eigen3::Eigen yaml-cpp Threads::Threads PRIVATE urdfdom::urdfdom_model)
target_compile_features(surgnav_core PUBLIC cxx_std_17)
set_target_properties(surgnav_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
# The uncertainty propagation is small fixed-size linear algebra on every lookup: -O3 (full unrolling and
# vectorisation of the 3x3 block loops) roughly halves its cost against the default -O2 of RelWithDebInfo.
target_compile_options(surgnav_core PRIVATE -O3)

# The core's gtests (core/test): one binary. In the catkin build the root CMakeLists.txt registers the same
# sources with catkin_add_gtest; standalone, they are a CTest test of their own.
if(SURGNAV_CORE_STANDALONE)
  option(SURGNAV_CORE_BUILD_TESTS "Build the core's gtests" ON)
  if(SURGNAV_CORE_BUILD_TESTS)
    find_package(GTest REQUIRED)
    find_package(orocos_kdl REQUIRED)  # the kinematic tests' reference FK
    enable_testing()
    file(GLOB SURGNAV_CORE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test/*.cpp)
    add_executable(surgnav_core_tests ${SURGNAV_CORE_TEST_SOURCES})
    target_include_directories(surgnav_core_tests BEFORE PRIVATE ${SURGNAV_ROS_POISON_DIR})
    target_include_directories(surgnav_core_tests SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
    target_compile_definitions(surgnav_core_tests PRIVATE
      SURGNAV_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/.."
      SURGNAV_SHARED_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../shared/data/real")
    target_link_libraries(surgnav_core_tests surgnav_core GTest::GTest ${orocos_kdl_LIBRARIES})
    add_test(NAME surgnav_core_tests COMMAND surgnav_core_tests WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/..)
  endif()

  # An installable CMake package: find_package(surgnav_core) gives the imported target surgnav::core.
  include(GNUInstallDirs)
  include(CMakePackageConfigHelpers)
  install(TARGETS surgnav_core EXPORT surgnav_coreTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT surgnav_coreTargets NAMESPACE surgnav:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surgnav_core)
  configure_package_config_file(cmake/surgnav_coreConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/surgnav_coreConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surgnav_core)
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/surgnav_coreConfigVersion.cmake
    COMPATIBILITY SameMinorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/surgnav_coreConfig.cmake
                ${CMAKE_CURRENT_BINARY_DIR}/surgnav_coreConfigVersion.cmake
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/surgnav_core)
endif()
