// surgnav_igtl_bridge: the navigation scene to 3D Slicer over OpenIGTLink (include/surgnav/igtl/igtl_bridge.h,
// doc/slicer.md).
#include <ros/ros.h>

#include "surgnav/igtl/igtl_bridge.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "surgnav_igtl_bridge");
  ros::NodeHandle nh, pnh("~");  // outside the try: the ROS_FATAL below must still be logged
  try {
    surgnav::IgtlBridge bridge{nh, pnh};
    bridge.initialize();
    ros::spin();  // one thread: the callbacks share the per-watch state
  } catch (const std::exception& e) {
    ROS_FATAL_STREAM("surgnav_igtl_bridge: " << e.what());
    return 1;
  } catch (...) {
    ROS_FATAL_STREAM("surgnav_igtl_bridge: unknown exception");
    return 1;
  }
  return 0;
}
