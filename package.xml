<?xml version="1.0"?>
<package format="3">
  <name>surgnav</name>
  <version>0.1.0</version>
  <description>
    Surgical navigation frame graph with uncertainty: chained poses of tracked tools, calibrations and
    registrations, with covariance, confidence and worst-case error bounds propagated along each chain.
  </description>
  <maintainer email="surgnav@example.org">surgnav developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend>cmake</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>roscpp</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_msgs</depend>
  <depend>tf2_eigen</depend>
  <depend>tf2_geometry_msgs</depend>
  <depend>rosbag</depend>
  <depend>eigen</depend>
  <depend>yaml-cpp</depend>
  <depend>urdfdom</depend>
  <!-- OpenIGTLink (surgnav_igtl_bridge, the 3D Slicer link): Debian's libopenigtlink-dev (1.11). rosdep has no
       key for it (none in rosdistro's rosdep/base.yaml), so it is not declared here, where `rosdep install`
       would fail on it: scripts/install_deps.sh installs it. -->

  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosbash</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>gtest</test_depend>
  <test_depend>benchmark</test_depend>
  <test_depend>orocos_kdl</test_depend>
  <!-- the python tools (scripts/) and tests -->
  <exec_depend>rospy</exec_depend>
  <exec_depend>python3-rospkg</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
</package>
