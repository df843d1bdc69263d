// Bounded-error analysis of a frame fitted to markers (the course notes' "Errors & sensitivity" slides).
//
// Model points b_k (body frame, m) are measured as v_k (tracker frame, m); the frame T_tracker_body = [R, t]
// is the least-squares fit (Arun/Umeyama, registration.h). The errors are bounded, not Gaussian:
//     ||dv_k||_inf <= eps   (each measured component),     ||db_k||_inf <= beta   (each model component).
// Linearising the fit about the truth (v_k = T b_k + dv_k - R db_k to first order) gives the estimate's
// offset T_est = T_true * dT(eta). With eta = [alpha; eps_t] in the body frame (internal convention
// of uncertain_transform.h), A_k = [-skew(b_k) I], M = sum A_k^T A_k, the frame error is exactly linear in the
// bounded errors z = [dv_1..dv_N; db_1..db_N]:
//     eta = S z,   S = M^-1 [A_1^T R^T ... A_N^T R^T,  -A_1^T ... -A_N^T].
// Any output y = G eta (rotation dtheta = R alpha, translation dt = R eps_t, a tip x = T q with
// dx = R [-skew(q) I] eta) is then a linear function y_j = c_j^T z over a box, whose maximum is attained
// at a vertex and equals, exactly,
//     max |y_j| = sum_i |c_ji| b_i       (b_i = eps for dv components, beta for db components).
// This is the closed-form solution of the per-component linear program of the slides (no LP solver
// needed). Per-axis bounds are exact for the linearised fit; the norm bound ||c||_2 reported alongside is the
// conventions' worst_case (doc/conventions.md section 4), an upper bound of the largest vector error.
// The linearisation holds while the rotation errors stay small (first order, accurate to ~1-2 % up to 0.1 rad).
#pragma once

#include <vector>

#include "surgnav/core/types.h"
#include "surgnav/core/uncertain_transform.h"

namespace surgnav {

/// Per-axis and norm worst case of one 3-vector output.
struct WorstCase3 {
  Vec3 axes = Vec3::Zero();  ///< max |y_j| per axis (m or rad), exact for the linearised fit
  double norm = 0.0;         ///< ||axes||_2: the conventions' worst_case, an upper bound of max ||y||
};

struct BoundedErrorResult {
  RigidPose T_tracker_body;   ///< the fitted pose (m)
  /// S: d eta / d z, 6 x 3N (eps only) or 6 x 6N (with beta), z = [dv (tracker frame); db (body frame)].
  Eigen::MatrixXd sensitivity;
  WorstCase3 rotation;        ///< dtheta = R alpha, tracker (parent) frame, rad
  WorstCase3 rotation_body;   ///< alpha, body frame, rad
  WorstCase3 translation;     ///< dt = R eps_t, tracker frame, m
  std::vector<Vec3> tips_tracker;        ///< T * q for each requested tip (m)
  std::vector<WorstCase3> tips;          ///< per tip, tracker frame (m)
  /// Per-component bounds [dt; dtheta] in the message convention, usable as the `bounds` argument of
  /// UncertainTransform::fromMessage (that keeps the per-component box, not the correlations).
  Vec6 message_bounds = Vec6::Zero();
  int marker_count = 0;          ///< N
  bool with_model_errors = false;  ///< sensitivity includes the db columns (model_bound > 0)
};

/// Bounded-error analysis. marker_bound = eps (m, >= 0), model_bound = beta (m, >= 0; 0 = exact model).
/// Throws as registerPoints() does for bad or degenerate markers, InvalidInputError for negative bounds.
BoundedErrorResult boundedErrorAnalysis(const std::vector<Vec3>& model_points_body,
                                        const std::vector<Vec3>& measured_points_tracker, double marker_bound,
                                        double model_bound = 0.0, const std::vector<Vec3>& tips_body = {});

/// Worst case of y = G eta over the box, for any 3 x 6 output map G of the frame error (helper, exact).
/// model_bound > 0 needs an analysis made with model_bound > 0 (InvalidInputError otherwise).
WorstCase3 boundedWorstCase(const Eigen::Matrix<double, 3, 6>& G, const BoundedErrorResult& analysis,
                            double marker_bound, double model_bound);

}  // namespace surgnav
