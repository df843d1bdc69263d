// surgnav_node: the navigation node (see include/surgnav/ros/navigation_node.h).
#include <ros/ros.h>

#include "surgnav/ros/navigation_node.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "surgnav");
  // Outside the try: destroying the last NodeHandle shuts ROS (and rosconsole) down, which silenced the
  // ROS_FATAL below when initialize() threw.
  ros::NodeHandle nh, pnh("~");
  try {
    surgnav::NavigationNode node{nh, pnh};
    node.initialize();
    node.spin();  // tracker input, services and long services on their own queues (navigation_node.h)
  } catch (const std::exception& e) {
    ROS_FATAL_STREAM("surgnav: " << e.what());
    return 1;
  }
  return 0;
}
