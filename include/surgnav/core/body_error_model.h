// Pose covariance of a tracked marker body from its marker layout and the marker FLE (ROS-free).
//
// The tracker fits the body pose T_tracker_body to the measured marker positions v_k = T b_k + e_k by least
// squares. To first order (the course notes' maximum-likelihood slide), in the core's internal convention
// (T_true = T_est * dT(eta), eta = [alpha; eps] in the BODY frame, uncertain_transform.h):
//     C = (sum_k A_k^T C_k'^-1 A_k)^-1,   A_k = [-skew(b_k)  I],   C_k' = R^T C_k R,
// with b_k the marker positions in the body frame (m) and C_k the marker FLE covariance in the tracker frame
// (m^2). For an isotropic FLE (C_k = sigma^2 I) C does not depend on the pose. This is the covariance of the
// ML fit; for an isotropic FLE it is also that of the plain (unweighted) SVD fit.
// A tool's tip error then follows from UncertainTransform::transformPoint on the returned pose.
#pragma once

#include <vector>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Typical optical-tracker marker accuracy (NDI Polaris class): 0.25 mm 3-D RMS per marker.
constexpr double kPolarisMarkerFleRms = 0.25e-3;

struct BodyErrorModel {
  Mat6 covariance = Mat6::Zero();   ///< internal convention, body frame (rad^2, m^2)
  Mat6 information = Mat6::Zero();  ///< sum_k A_k^T C_k'^-1 A_k
  double condition_number = 0.0;    ///< sqrt(lambda_max / lambda_min) of the information (mixed units)
  Vec3 centroid = Vec3::Zero();     ///< marker centroid (m, body frame)
  Vec3 principal_spreads = Vec3::Zero();  ///< RMS extent along the principal axes (m), descending
};

/// Isotropic marker FLE given as its 3-D RMS fle_rms (m): C_k = (fle_rms^2 / 3) I.
/// Throws DegenerateInputError for fewer than 3 markers or a collinear layout (second principal spread
/// below collinearity_limit of the first), InvalidInputError for NaN or fle_rms <= 0.
BodyErrorModel markerBodyErrorModel(const std::vector<Vec3>& markers_body, double fle_rms,
                                    double collinearity_limit = 1e-4);

/// Per-marker 3x3 FLE covariance C_k (m^2) in the TRACKER frame, for a body at orientation R_tracker_body.
BodyErrorModel markerBodyErrorModel(const std::vector<Vec3>& markers_body, const std::vector<Mat3>& C_tracker,
                                    const Mat3& R_tracker_body = Mat3::Identity(),
                                    double collinearity_limit = 1e-4);

/// The measured body pose T_tracker_body with the model's covariance attached (internal convention).
UncertainTransform bodyPoseWithCovariance(const Mat3& R_tracker_body, const Vec3& t_tracker_body,
                                          const BodyErrorModel& model);

}  // namespace surgnav
