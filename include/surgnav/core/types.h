// Eigen aliases shared by the core. Units: metres and radians everywhere (REP 103).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace surgnav {

using Vec3 = Eigen::Vector3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat3 = Eigen::Matrix3d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat36 = Eigen::Matrix<double, 3, 6>;
using Quat = Eigen::Quaterniond;

}  // namespace surgnav
