// The navigation scene shared by the tf2 comparisons (bench_chain, bench_frame_graph, profile_core): poses (m, rad)
// of the edges and the conversion to the TransformStamped that tf2::BufferCore takes.
#pragma once

#include <string>

#include <geometry_msgs/TransformStamped.h>

#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav::bench {

struct Pose {
  Mat3 R;
  Vec3 t;
};

// A CT registration and a 0.15 m tip offset.
inline const Pose kPatientRefCt{matrixFromRpy(0.02, 0.01, -0.03), Vec3(-0.10, 0.08, 0.02)};
inline const Pose kPointerTip{Mat3::Identity(), Vec3(0.0, 0.0, -0.15)};

// The tracked bodies of bench_chain (m, rad), about 1.5 m from the camera, and their covariance.
inline const Pose kTrackerPatientRef{matrixFromRpy(0.1, -0.2, 0.3), Vec3(0.05, -0.02, -1.50)};
inline const Pose kTrackerPointer{matrixFromRpy(-0.4, 0.2, 1.0), Vec3(0.12, 0.04, -1.45)};
inline Mat6 trackerCovariance() {
  Vec6 s;
  s << 2.5e-4, 2.5e-4, 5e-4, 1e-3, 1e-3, 5e-4;  // m, rad
  return s.cwiseAbs2().asDiagonal();
}

/// The four edges of the navigation chain ct <- patient_ref <- tracker -> pointer -> tip with their covariances.
struct ChainEdges {
  UncertainTransform T_tracker_ref =
      UncertainTransform::fromMessage(kTrackerPatientRef.R, kTrackerPatientRef.t, trackerCovariance());
  UncertainTransform T_tracker_pointer =
      UncertainTransform::fromMessage(kTrackerPointer.R, kTrackerPointer.t, trackerCovariance());
  UncertainTransform T_ref_ct = UncertainTransform::fromMessage(kPatientRefCt.R, kPatientRefCt.t, 1e-6 * Mat6::Identity());
  UncertainTransform T_pointer_tip =
      UncertainTransform::fromMessage(kPointerTip.R, kPointerTip.t, 1e-8 * Mat6::Identity());
};

inline geometry_msgs::TransformStamped toMsg(const Pose& p, const std::string& parent, const std::string& child,
                                             double stamp) {
  geometry_msgs::TransformStamped m;
  m.header.frame_id = parent;
  m.child_frame_id = child;
  m.header.stamp = ros::Time(stamp);
  m.transform.translation.x = p.t.x();
  m.transform.translation.y = p.t.y();
  m.transform.translation.z = p.t.z();
  const Quat q(p.R);
  m.transform.rotation.x = q.x();
  m.transform.rotation.y = q.y();
  m.transform.rotation.z = q.z();
  m.transform.rotation.w = q.w();
  return m;
}

}  // namespace surgnav::bench
