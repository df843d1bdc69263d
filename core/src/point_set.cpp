#include "surgnav/core/point_set.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <sstream>

#include "surgnav/core/errors.h"

namespace surgnav {

PrincipalLayout principalLayout(const std::vector<Vec3>& pts) {
  PrincipalLayout L;
  if (pts.empty()) throw InvalidInputError("principal layout of an empty point set");
  for (const Vec3& p : pts) L.centroid += p;
  L.centroid /= static_cast<double>(pts.size());
  Mat3 S = Mat3::Zero();
  for (const Vec3& p : pts) {
    const Vec3 d = p - L.centroid;
    S.noalias() += d * d.transpose();
  }
  S /= static_cast<double>(pts.size());
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(S);
  for (int k = 0; k < 3; ++k) {
    L.eigenvalues(k) = std::max(eig.eigenvalues()(2 - k), 0.0);
    L.spreads(k) = std::sqrt(L.eigenvalues(k));
    L.axes.col(k) = eig.eigenvectors().col(2 - k);
  }
  return L;
}

void checkNotDegenerate(const PrincipalLayout& L, const std::string& what, double collinearity_limit,
                        double coincidence_limit) {
  if (!(L.spreads(0) > coincidence_limit) && !(coincidence_limit > 0.0 && L.spreads(0) >= coincidence_limit)) {
    std::ostringstream s;
    s << what << " coincident: first principal spread " << L.spreads(0) << " m, limit " << coincidence_limit << " m";
    throw DegenerateInputError(s.str());
  }
  const double ratio = L.spreads(1) / L.spreads(0);
  if (!(ratio >= collinearity_limit)) {
    std::ostringstream s;
    s << what << " collinear: second principal spread " << ratio << " of the first, limit " << collinearity_limit;
    throw DegenerateInputError(s.str());
  }
}

Mat3 arunRotation(const Mat3& H, bool* reflection_corrected) {
  const Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const bool flip = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0;
  if (reflection_corrected) *reflection_corrected = flip;
  const Vec3 D(1.0, 1.0, flip ? -1.0 : 1.0);
  return svd.matrixV() * D.asDiagonal() * svd.matrixU().transpose();
}

}  // namespace surgnav
