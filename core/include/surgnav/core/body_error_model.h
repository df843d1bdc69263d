// Pose covariance of a tracked marker body from its marker layout and the marker FLE (ROS-free).
//
// The tracker fits the body pose T_tracker_body to the measured marker positions v_k = T b_k + e_k,
// e_k ~ N(0, C_k) (C_k in the TRACKER frame, m^2; b_k the marker positions in the body frame, m). In the core's
// internal convention (T_true = T_est * dT(eta), eta = [alpha; eps] in the BODY frame, uncertain_transform.h)
// the body-frame residual is R^T (v_k - T b_k) = A_k eta + R^T e_k to first order, with
//     A_k = [-skew(b_k)  I],   C_k' = R^T C_k R   (the FLE in the body frame).
// The covariance depends on how the pose is fitted (BodyFitType):
// - UnweightedSvd (the default): the plain least-squares fit of Arun / Umeyama, min sum |v_k - T b_k|^2, which
//   is what optical trackers report and what the simulator (sim_scenario.h) does. Its covariance is the
//   sandwich
//       C = M^-1 (sum_k A_k^T C_k' A_k) M^-1,   M = sum_k A_k^T A_k;
// - MaximumLikelihood: the Mahalanobis fit min sum r_k^T C_k^-1 r_k (registration.h's anisotropic_fit), with
//       C = (sum_k A_k^T C_k'^-1 A_k)^-1 = information^-1,
//   the Cramer-Rao bound: never larger than the sandwich, so reporting it for an SVD-fitted tracker is
//   optimistic. Example: the default pointer (markers [0,0,0], [0,0,0.05], [0,0.025,0.1], [0,-0.025,0.135] m,
//   tip [0,0,-0.16] m) with FLE sd (0.1, 0.1, 0.3) mm per tracker axis has a tip RMS of 0.364 mm (ML) against
//   0.409 mm (SVD) at R = I, 0.579 against 0.719 mm at R = Ry(71 deg) Rz(19 deg), and 0.455 against 0.644 mm
//   (RMS) over the simulator's 100 s timeline; Monte Carlo of both fits in test_body_error_model.cpp.
// For an isotropic FLE, C_k = c I (isIsotropicFle), both give C = c M^-1, independent of the pose.
// A tool's tip error then follows from UncertainTransform::transformPoint on the returned pose.
#pragma once

#include <vector>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Typical optical-tracker marker accuracy (NDI Polaris class): 0.25 mm 3-D RMS per marker.
constexpr double kPolarisMarkerFleRms = 0.25e-3;

/// The estimator the tracker uses to fit the body pose; the model's covariance is that estimator's.
enum class BodyFitType {
  UnweightedSvd,     ///< plain least squares (Arun / Umeyama SVD): sandwich M^-1 (sum A^T C' A) M^-1
  MaximumLikelihood  ///< FLE-weighted (Mahalanobis) fit: (sum A^T C'^-1 A)^-1
};
const char* toString(BodyFitType fit);

struct BodyErrorModel {
  Mat6 covariance = Mat6::Zero();   ///< of the fit below; internal convention, body frame (rad^2, m^2)
  /// sum_k A_k^T C_k'^-1 A_k, the Fisher information of the pose (whichever the fit): its inverse is the ML
  /// covariance, a lower bound of any unbiased fit's.
  Mat6 information = Mat6::Zero();
  BodyFitType fit = BodyFitType::UnweightedSvd;  ///< the fit `covariance` belongs to
  double condition_number = 0.0;    ///< sqrt(lambda_max / lambda_min) of the information (mixed units)
  Vec3 centroid = Vec3::Zero();     ///< marker centroid (m, body frame)
  Vec3 principal_spreads = Vec3::Zero();  ///< RMS extent along the principal axes (m), descending
};

/// Isotropic marker FLE given as its 3-D RMS fle_rms (m): C_k = (fle_rms^2 / 3) I. Both fits coincide here
/// (the result says UnweightedSvd). Throws DegenerateInputError for fewer than 3 markers or a collinear layout
/// (second principal spread below collinearity_limit of the first), InvalidInputError for NaN or fle_rms <= 0.
BodyErrorModel markerBodyErrorModel(const std::vector<Vec3>& markers_body, double fle_rms,
                                    double collinearity_limit = 1e-4);

/// Per-marker 3x3 FLE covariance C_k (m^2) in the TRACKER frame, for a body at orientation R_tracker_body,
/// fitted by `fit` (default: the unweighted SVD fit of trackers and the simulator). Throws as above, and
/// InvalidInputError for a count mismatch, a non-rotation or a covariance that is not positive definite.
BodyErrorModel markerBodyErrorModel(const std::vector<Vec3>& markers_body, const std::vector<Mat3>& C_tracker,
                                    const Mat3& R_tracker_body = Mat3::Identity(),
                                    BodyFitType fit = BodyFitType::UnweightedSvd,
                                    double collinearity_limit = 1e-4);

/// The one isotropy rule for marker FLE (node, scene and simulator): true when every C_k equals c I within
/// rel_tol, elementwise: max_k max_ij |C_k - c I|_ij <= rel_tol * c, with c = mean_k trace(C_k) / 3 > 0 (so
/// the markers must also agree with each other). Then markerBodyErrorModel(markers, C, R) does not depend on
/// R and both fits agree, to a relative O(rel_tol): compute it once. Default 1e-6, far above the rounding of
/// covariances read from text (1e-15) and far below first-order accuracy (1e-2). False for a non-finite
/// entry; throws InvalidInputError for an empty list or rel_tol not finite or < 0.
bool isIsotropicFle(const std::vector<Mat3>& C_tracker, double rel_tol = 1e-6);

/// The measured body pose T_tracker_body with the model's covariance attached (internal convention).
UncertainTransform bodyPoseWithCovariance(const Mat3& R_tracker_body, const Vec3& t_tracker_body,
                                          const BodyErrorModel& model);

}  // namespace surgnav
