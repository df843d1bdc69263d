// Point sets: the principal layout (centroid, principal spreads and axes), the degeneracy rule (coincident or
// collinear points) and the Arun/Umeyama rotation of a paired-point fit. One place for registration,
// marker bodies and the simulated tracker.
#pragma once

#include <string>
#include <vector>

#include "surgnav/core/types.h"

namespace surgnav {

struct PrincipalLayout {
  Vec3 centroid = Vec3::Zero();
  Vec3 spreads = Vec3::Zero();      ///< RMS extent along the principal axes (m), descending
  Mat3 axes = Mat3::Identity();     ///< columns: the principal axes, matching spreads
  Vec3 eigenvalues = Vec3::Zero();  ///< spreads^2 (m^2), descending
};

/// The layout of a non-empty point set (the eigen-decomposition of the centred second moment).
PrincipalLayout principalLayout(const std::vector<Vec3>& points);

/// DegenerateInputError "<what> coincident: first principal spread ... m, limit ... m" when the first spread is
/// below coincidence_limit (m), "<what> collinear: second principal spread ... of the first, limit ..." when the
/// second is below collinearity_limit times the first.
void checkNotDegenerate(const PrincipalLayout& layout, const std::string& what, double collinearity_limit,
                        double coincidence_limit = 0.0);

/// The rotation of the least-squares fit y = R x + t from the (weighted) cross-covariance
/// H = sum w (x - cx)(y - cy)^T (Arun, Huang & Blostein 1987): R = V D U^T for H = U S V^T, with Umeyama's
/// reflection guard D = diag(1, 1, sign det(V U^T)). `reflection_corrected` (optional) tells whether D flipped.
Mat3 arunRotation(const Mat3& H, bool* reflection_corrected = nullptr);

}  // namespace surgnav
