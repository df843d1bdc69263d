// The one place where ROS messages and surgnav core types are converted (doc/conventions.md sections 1-4, 6),
// in src/conversions/ (the library surgnav_conversions that the node, the simulator and the bridge link):
// conversions_geometry.h (geometry, covariances, time: the bridge and the simulator need no more),
// conversions_session.h (tracker input, lookups, the services), conversions_status.h (listings and diagnostics).
//
// - Units: SI in and out. The only unit change is an explicit `scale` argument (tracker unit -> metres).
// - Quaternions: messages store (x, y, z, w); the swap to Eigen's (w, x, y, z) goes through
//   surgnav::quaternionFromXyzw / quaternionToXyzw.
// - Covariances: boost::array<double, 36> is row-major over [dx, dy, dz, drx, dry, drz] in the public message
//   convention (section 3: dt, dtheta in the header / parent / target frame); Mat6 here is in the same
//   convention. Internal (right-perturbation) covariances never appear in a message: UncertainTransform's
//   messageCovariance() / fromMessage() do that conversion.
// - Everything that comes from outside is validated; bad input throws surgnav::InvalidInputError whose message
//   names `what` (the caller's description of the input, e.g. "pose of 'pointer'") and the field.
#pragma once

#include "surgnav/ros/conversions_geometry.h"
#include "surgnav/ros/conversions_session.h"
#include "surgnav/ros/conversions_status.h"
