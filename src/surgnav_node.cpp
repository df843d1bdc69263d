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
    ros::AsyncSpinner spinner(4);  // tracker input keeps flowing while a service waits or saves
    spinner.start();
    ros::waitForShutdown();
  } catch (const std::exception& e) {
    ROS_FATAL_STREAM("surgnav: " << e.what());
    return 1;
  }
  return 0;
}
