// Helpers shared by the conversion files of the ROS layer (conversions.cpp, conversions_status.cpp).
#pragma once

#include <ros/time.h>

#include "surgnav/core/time.h"

namespace surgnav::ros_conv::detail {

/// A core time as a ROS time; 0 for a time a ros::Time cannot hold (invalid, negative, past 2106).
ros::Time stampOrZero(Stamp t);

}  // namespace surgnav::ros_conv::detail
