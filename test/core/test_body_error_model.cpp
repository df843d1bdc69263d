// Marker-body pose covariance C = (sum A_k^T C_k^-1 A_k)^-1: analytic case, Monte Carlo, degenerate layouts.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include <Eigen/Cholesky>

#include "surgnav/core/body_error_model.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {
// A four-marker tool (NDI-passive-like, off-centre origin), m.
std::vector<Vec3> toolMarkers() {
  return {Vec3(0.0, 0.0, 0.0), Vec3(0.0, 0.050, 0.0), Vec3(0.030, 0.085, 0.0), Vec3(-0.035, 0.110, 0.010)};
}

// Monte Carlo covariance of eta (T_true = T_est dT(eta)) from refitting noisy markers.
Mat6 simulateEta(const std::vector<Vec3>& b, const Mat3& R, const Vec3& t, const std::vector<Mat3>& L, bool ml,
                 const std::vector<Mat3>& C, int K, std::mt19937& rng, const Vec3& tip, double* tip_ms) {
  std::normal_distribution<double> g(0.0, 1.0);
  RegistrationProblem P;
  P.moving_points = b;
  if (ml) P.fle_covariances = C;
  RegistrationOptions o;
  o.anisotropic_fit = ml;
  Mat6 S = Mat6::Zero();
  double ss = 0;
  for (int k = 0; k < K; ++k) {
    P.fixed_points.clear();
    for (std::size_t i = 0; i < b.size(); ++i) P.fixed_points.push_back(R * b[i] + t + L[i] * Vec3(g(rng), g(rng), g(rng)));
    const RegistrationResult r = registerPoints(P, o);
    const Mat3& Re = r.T_fixed_moving.rotation();
    Vec6 eta;
    eta << logSO3(Re.transpose() * R), Re.transpose() * (t - r.T_fixed_moving.translation());
    S += eta * eta.transpose();
    ss += (r.T_fixed_moving.transformPoint(tip) - (R * tip + t)).squaredNorm();
  }
  *tip_ms = ss / K;
  return S / K;
}
}  // namespace

TEST(BodyErrorModel, AnalyticCentredSquare) {
  // Square of half-side a in the xy plane, centred: H = diag(rotation block, N/s2 I), per-axis s2 = fle^2/3.
  const double a = 0.04, fle = 0.25e-3, s2 = fle * fle / 3;
  const std::vector<Vec3> b = {Vec3(a, a, 0), Vec3(-a, a, 0), Vec3(-a, -a, 0), Vec3(a, -a, 0)};
  const BodyErrorModel m = markerBodyErrorModel(b, fle);
  // sum (|b|^2 I - b b^T) = diag(4a^2, 4a^2, 8a^2)
  EXPECT_NEAR(m.covariance(0, 0), s2 / (4 * a * a), 1e-12 * s2 / (a * a));
  EXPECT_NEAR(m.covariance(1, 1), s2 / (4 * a * a), 1e-12 * s2 / (a * a));
  EXPECT_NEAR(m.covariance(2, 2), s2 / (8 * a * a), 1e-12 * s2 / (a * a));
  for (int i = 3; i < 6; ++i) EXPECT_NEAR(m.covariance(i, i), s2 / 4, 1e-12 * s2);
  EXPECT_LT((m.covariance.topRightCorner<3, 3>().norm()), 1e-12 * s2 / a);
  // Per-marker C_k = s2 I gives the same; for isotropic FLE the pose does not matter.
  const BodyErrorModel m2 = markerBodyErrorModel(b, std::vector<Mat3>(4, s2 * Mat3::Identity()),
                                                 rodrigues(Vec3(1, 1, 0), 0.7));
  EXPECT_LT((m2.covariance - m.covariance).norm(), 1e-9 * m.covariance.norm());
  // Off-centre origin: translation variance grows with the lever arm, rotation block does not change.
  std::vector<Vec3> shifted;
  for (const Vec3& p : b) shifted.push_back(p + Vec3(0, 0.1, 0));
  const BodyErrorModel m3 = markerBodyErrorModel(shifted, fle);
  EXPECT_LT((m3.covariance.topLeftCorner<3, 3>() - m.covariance.topLeftCorner<3, 3>()).norm(),
            1e-9 * m.covariance.norm());
  EXPECT_GT(m3.covariance(3, 3), m.covariance(3, 3));
  // Into the frame graph.
  const UncertainTransform T = bodyPoseWithCovariance(Mat3::Identity(), Vec3(0, 0, 1), m);
  EXPECT_LT((T.covariance() - m.covariance).norm(), 1e-12 * m.covariance.norm());
}

TEST(BodyErrorModel, MonteCarloIsotropic) {
  std::mt19937 rng(20);
  const auto b = toolMarkers();
  const double fle = kPolarisMarkerFleRms;
  const BodyErrorModel m = markerBodyErrorModel(b, fle);
  const Mat3 R = rodrigues(Vec3(0.3, -1, 0.2), 2.2);
  const Vec3 t(0.1, -0.05, -1.5);
  const Vec3 tip(0.0, -0.15, 0.0);  // 15 cm stylus tip
  const std::vector<Mat3> L(b.size(), fle / std::sqrt(3.0) * Mat3::Identity());
  double tip_ms = 0;
  const Mat6 sim = simulateEta(b, R, t, L, false, {}, 30000, rng, tip, &tip_ms);
  const double rel = (sim - m.covariance).norm() / m.covariance.norm();
  const UncertainPoint up = bodyPoseWithCovariance(R, t, m).transformPoint(tip, Mat3::Zero());
  const double tip_pred = std::sqrt(up.covariance.trace()), tip_sim = std::sqrt(tip_ms);
  double worst_diag = 0;
  for (int i = 0; i < 6; ++i) worst_diag = std::max(worst_diag, std::abs(sim(i, i) / m.covariance(i, i) - 1));
  std::printf("[ MC BODY] isotropic: |dC|_F/|C|_F %.4f, worst diagonal %.4f, tip RMS predicted %.4f mm simulated "
              "%.4f mm\n", rel, worst_diag, tip_pred * 1e3, tip_sim * 1e3);
  EXPECT_LT(rel, 0.03);
  EXPECT_LT(worst_diag, 0.03);
  EXPECT_NEAR(tip_pred / tip_sim, 1.0, 0.03);
}

TEST(BodyErrorModel, MonteCarloAnisotropicTrackerFrame) {
  std::mt19937 rng(21);
  const auto b = toolMarkers();
  const Mat3 R = rodrigues(Vec3(1, 0.5, -0.2), 0.9);
  const Vec3 t(-0.1, 0.05, -1.2);
  // Camera depth (tracker z) three times worse than lateral, in the TRACKER frame.
  const double s = 0.1e-3;
  std::vector<Mat3> C, L;
  for (std::size_t k = 0; k < b.size(); ++k) {
    const Mat3 Ck = Vec3(s * s, s * s, 9 * s * s).asDiagonal();
    C.push_back(Ck);
    L.push_back(Ck.llt().matrixL());
  }
  const BodyErrorModel m = markerBodyErrorModel(b, C, R);
  double tip_ms = 0;
  const Mat6 sim = simulateEta(b, R, t, L, true, C, 30000, rng, Vec3(0, -0.15, 0), &tip_ms);
  const double rel = (sim - m.covariance).norm() / m.covariance.norm();
  std::printf("[ MC BODY] anisotropic (ML fit): |dC|_F/|C|_F %.4f\n", rel);
  EXPECT_LT(rel, 0.03);
  // The anisotropic covariance depends on the orientation.
  const BodyErrorModel m_other = markerBodyErrorModel(b, C, Mat3::Identity());
  EXPECT_GT((m_other.covariance - m.covariance).norm() / m.covariance.norm(), 0.05);
}

TEST(BodyErrorModel, DegenerateAndInvalidLayoutsAreRefused) {
  EXPECT_THROW(markerBodyErrorModel({Vec3(0, 0, 0), Vec3(0.05, 0, 0)}, 0.25e-3), DegenerateInputError);
  EXPECT_THROW(markerBodyErrorModel({Vec3(0, 0, 0), Vec3(0.05, 0, 0), Vec3(0.1, 1e-9, 0)}, 0.25e-3),
               DegenerateInputError);
  EXPECT_THROW(markerBodyErrorModel(std::vector<Vec3>(3, Vec3(0.1, 0, 0)), 0.25e-3), DegenerateInputError);
  EXPECT_THROW(markerBodyErrorModel(toolMarkers(), 0.0), InvalidInputError);
  EXPECT_THROW(markerBodyErrorModel(toolMarkers(), std::nan("")), InvalidInputError);
  auto b = toolMarkers();
  b[1].y() = std::nan("");
  EXPECT_THROW(markerBodyErrorModel(b, 0.25e-3), InvalidInputError);
  EXPECT_THROW(markerBodyErrorModel(toolMarkers(), std::vector<Mat3>(3, Mat3::Identity())), InvalidInputError);
  EXPECT_THROW(markerBodyErrorModel(toolMarkers(), std::vector<Mat3>(4, Mat3::Zero())), InvalidInputError);
}
