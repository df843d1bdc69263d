// Helpers shared by the conversion files of the ROS layer (conversions.cpp, conversions_status.cpp).
#pragma once

#include <ros/time.h>

#include <string>

namespace surgnav::ros_conv::detail {

/// A number as the messages' text fields show it (ostream default precision).
std::string fmt(double v);
/// A core time (s) as a ROS time; 0 for a time a ros::Time cannot hold (NaN, negative, past 2106).
ros::Time stampOrZero(double seconds);

}  // namespace surgnav::ros_conv::detail
