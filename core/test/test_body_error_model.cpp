// Marker-body pose covariance (SVD sandwich and ML): analytic case, Monte Carlo of both fits, isotropy rule,
// degenerate layouts.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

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
  // Each fit against its own model (this test used to compare the ML fit with the then only, ML, model; the
  // default is now the SVD sandwich, so the fit type is explicit).
  for (const BodyFitType fit : {BodyFitType::MaximumLikelihood, BodyFitType::UnweightedSvd}) {
    const bool ml = fit == BodyFitType::MaximumLikelihood;
    const BodyErrorModel m = markerBodyErrorModel(b, C, R, fit);
    EXPECT_EQ(m.fit, fit);
    double tip_ms = 0;
    const Mat6 sim = simulateEta(b, R, t, L, ml, C, 30000, rng, Vec3(0, -0.15, 0), &tip_ms);
    const double rel = (sim - m.covariance).norm() / m.covariance.norm();
    std::printf("[ MC BODY] anisotropic (%s fit): |dC|_F/|C|_F %.4f\n", toString(fit), rel);
    EXPECT_LT(rel, 0.03) << toString(fit);
    // The anisotropic covariance depends on the orientation.
    const BodyErrorModel m_other = markerBodyErrorModel(b, C, Mat3::Identity(), fit);
    EXPECT_GT((m_other.covariance - m.covariance).norm() / m.covariance.norm(), 0.05) << toString(fit);
  }
}

namespace {
// Whitened discrepancy |L^-1 S L^-T - I|_F / |I|_F of an empirical covariance S against a model C = L L^T:
// unit-free (the rad^2 and m^2 blocks count alike); Monte Carlo noise with K draws is about sqrt(7 / K).
double whitenedError(const Mat6& S, const Mat6& C) {
  const Eigen::LLT<Mat6> llt(C);
  const Mat6 Li = llt.matrixL().solve(Mat6::Identity());
  return (Li * S * Li.transpose() - Mat6::Identity()).norm() / std::sqrt(6.0);
}

double tipRms(const Mat3& R, const Vec3& t, const BodyErrorModel& m, const Vec3& tip) {
  return std::sqrt(bodyPoseWithCovariance(R, t, m).transformPoint(tip, Mat3::Zero()).covariance.trace());
}
}  // namespace

TEST(BodyErrorModel, DefaultPointerAnisotropicFleBothFitsMonteCarlo) {
  // The default scene's pointer, FLE sd (0.1, 0.1, 0.3) mm per tracker axis (camera depth z worst), tip at
  // [0, 0, -0.16] m. The ML covariance (the only model before) under-reports the tip error of the SVD fit that
  // trackers and the simulator use; the default is now the SVD sandwich. Three orientations: R = I, a tilt, and
  // R = Ry(71 deg) Rz(19 deg), where the figures of the review (0.577 mm reported, 0.721 mm true; its pose
  // was not given) occur: 0.579 / 0.719 mm (that orientation was found by a search over rotations).
  const std::vector<Vec3> b = {Vec3(0, 0, 0), Vec3(0, 0, 0.05), Vec3(0, 0.025, 0.1), Vec3(0, -0.025, 0.135)};
  const Vec3 tip(0, 0, -0.16);
  const Vec3 sd(0.1e-3, 0.1e-3, 0.3e-3);
  const std::vector<Mat3> C(b.size(), Mat3(sd.cwiseAbs2().asDiagonal()));
  const std::vector<Mat3> L(b.size(), Mat3(sd.asDiagonal()));
  ASSERT_FALSE(isIsotropicFle(C));
  const Vec3 t(0.05, -0.02, -1.1);
  const BodyErrorModel def = markerBodyErrorModel(b, C);
  EXPECT_EQ(def.fit, BodyFitType::UnweightedSvd);
  // The ML covariance is the lower bound: sandwich - ML is positive semi-definite.
  const Mat6 diff = def.covariance - def.information.inverse();
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<Mat6>(diff).eigenvalues().minCoeff(), -1e-12 * def.covariance.norm());

  struct Pose {
    const char* name;
    Mat3 R;
    double svd_mm, ml_mm;  // model tip RMS (mm), asserted to +-0.002 mm
  };
  const Mat3 R_review = rodrigues(Vec3::UnitY(), 71.0 * M_PI / 180) * rodrigues(Vec3::UnitZ(), 19.0 * M_PI / 180);
  const std::vector<Pose> poses = {{"R = I", Mat3::Identity(), 0.409, 0.364},
                                   {"tilted", rodrigues(Vec3(0.4, 1.0, -0.3), 0.8), -1, -1},
                                   {"Ry(71)Rz(19)", R_review, 0.719, 0.579}};
  std::mt19937 rng(22);
  const int K = 25000;
  for (const Pose& pose : poses) {
    const Mat3& R = pose.R;
    double rms_model[2], rms_sim[2];
    Mat6 sims[2], models[2];
    for (const BodyFitType fit : {BodyFitType::UnweightedSvd, BodyFitType::MaximumLikelihood}) {
      const int i = fit == BodyFitType::MaximumLikelihood;
      const BodyErrorModel m = markerBodyErrorModel(b, C, R, fit);
      double tip_ms = 0;
      sims[i] = simulateEta(b, R, t, L, i == 1, C, K, rng, tip, &tip_ms);
      models[i] = m.covariance;
      rms_model[i] = tipRms(R, t, m, tip);
      rms_sim[i] = std::sqrt(tip_ms);
      const double w = whitenedError(sims[i], m.covariance);
      const double rel = (sims[i] - m.covariance).norm() / m.covariance.norm();
      std::printf("[ MC BODY] pointer %-18s fit, %-12s: tip RMS model %.4f mm, simulated %.4f mm (%+.2f %%); "
                  "whitened |dC| %.4f, |dC|_F/|C|_F %.4f\n", toString(fit), pose.name, rms_model[i] * 1e3,
                  rms_sim[i] * 1e3, 100 * (rms_model[i] / rms_sim[i] - 1), w, rel);
      EXPECT_NEAR(rms_model[i] / rms_sim[i], 1.0, 0.03) << toString(fit) << ", " << pose.name;
      EXPECT_LT(w, 0.04) << toString(fit) << ", " << pose.name;
      EXPECT_LT(rel, 0.04) << toString(fit) << ", " << pose.name;
    }
    if (pose.svd_mm > 0) {
      EXPECT_NEAR(rms_model[0] * 1e3, pose.svd_mm, 0.002) << pose.name;
      EXPECT_NEAR(rms_model[1] * 1e3, pose.ml_mm, 0.002) << pose.name;
    }
    // The default reports the SVD fit's figure.
    EXPECT_NEAR(tipRms(R, t, markerBodyErrorModel(b, C, R), tip), rms_model[0], 1e-15) << pose.name;
    // Each model is wrong for the other fit, and the check tells them apart.
    EXPECT_GT(whitenedError(sims[0], models[1]), 0.15) << pose.name;
    EXPECT_GT(rms_sim[0] / rms_model[1], 1.1) << pose.name;  // the ML figure under-reports the SVD fit
  }
}

TEST(BodyErrorModel, IsotropicFleBothFitsAgree) {
  const auto b = toolMarkers();
  const double fle = 0.25e-3, s2 = fle * fle / 3;
  const std::vector<Mat3> C(b.size(), s2 * Mat3::Identity());
  ASSERT_TRUE(isIsotropicFle(C));
  const BodyErrorModel iso = markerBodyErrorModel(b, fle);
  for (const Mat3& R : {Mat3(Mat3::Identity()), rodrigues(Vec3(1, -2, 0.5), 2.5)}) {
    const BodyErrorModel svd = markerBodyErrorModel(b, C, R, BodyFitType::UnweightedSvd);
    const BodyErrorModel ml = markerBodyErrorModel(b, C, R, BodyFitType::MaximumLikelihood);
    EXPECT_LT((svd.covariance - ml.covariance).norm(), 1e-10 * ml.covariance.norm());
    EXPECT_LT((svd.covariance - iso.covariance).norm(), 1e-10 * iso.covariance.norm());
    EXPECT_LT((svd.information - ml.information).norm(), 1e-12 * ml.information.norm());
    EXPECT_NEAR(svd.condition_number, ml.condition_number, 1e-9 * ml.condition_number);
  }
}

TEST(BodyErrorModel, IsotropyRule) {
  const double c = 0.25e-3 * 0.25e-3 / 3;  // ~2e-8 m^2
  std::vector<Mat3> C(4, c * Mat3::Identity());
  EXPECT_TRUE(isIsotropicFle(C));
  EXPECT_TRUE(isIsotropicFle({c * Mat3::Identity()}, 1e-15));
  // Within the default 1e-6: rounding of a text file; beyond it: real anisotropy or unequal markers.
  C[1](2, 2) *= 1 + 1e-9;
  EXPECT_TRUE(isIsotropicFle(C));
  C[1](2, 2) = c * (1 + 1e-5);
  EXPECT_FALSE(isIsotropicFle(C));
  EXPECT_TRUE(isIsotropicFle(C, 1e-4));
  C = std::vector<Mat3>(4, c * Mat3::Identity());
  C[2] *= 1.01;  // each isotropic, markers unequal
  EXPECT_FALSE(isIsotropicFle(C, 1e-3));
  C = std::vector<Mat3>(4, c * Mat3::Identity());
  C[0](0, 1) = C[0](1, 0) = 0.01 * c;  // correlated axes
  EXPECT_FALSE(isIsotropicFle(C, 1e-3));
  EXPECT_TRUE(isIsotropicFle(C, 0.02));
  EXPECT_FALSE(isIsotropicFle(std::vector<Mat3>(4, Mat3(Vec3(c, c, 9 * c).asDiagonal())), 1e-3));
  EXPECT_FALSE(isIsotropicFle(std::vector<Mat3>(4, Mat3::Zero())));
  C = std::vector<Mat3>(4, c * Mat3::Identity());
  C[3](1, 1) = std::nan("");
  EXPECT_FALSE(isIsotropicFle(C));
  EXPECT_THROW(isIsotropicFle({}), InvalidInputError);
  EXPECT_THROW(isIsotropicFle(std::vector<Mat3>(4, c * Mat3::Identity()), -1.0), InvalidInputError);
  // What the tolerance buys: covariances within rel_tol of c I give a pose covariance within a small multiple
  // of rel_tol of the isotropic one, for both fits and any orientation.
  const double tol = 1e-3;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const auto b = toolMarkers();
  C.clear();
  for (std::size_t k = 0; k < b.size(); ++k) {
    Mat3 E;
    for (int i = 0; i < 9; ++i) E(i / 3, i % 3) = u(rng);
    C.push_back(c * Mat3::Identity() + 0.5 * tol * c * (E + E.transpose()) / 2);
  }
  ASSERT_TRUE(isIsotropicFle(C, tol));
  const BodyErrorModel iso = markerBodyErrorModel(b, std::sqrt(3 * c));
  for (const BodyFitType fit : {BodyFitType::UnweightedSvd, BodyFitType::MaximumLikelihood}) {
    const BodyErrorModel m = markerBodyErrorModel(b, C, rodrigues(Vec3(0.2, 1, 0.3), 1.3), fit);
    EXPECT_LT((m.covariance - iso.covariance).norm() / iso.covariance.norm(), 10 * tol) << toString(fit);
  }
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
