// Paired-point registration: analytic cases, Monte Carlo against the predicted FRE/TRE/covariance,
// reflection guard, degenerate inputs, and real recordings (BARD, PLUS landmarks) against Eigen::umeyama.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <Eigen/Geometry>

#include "surgnav/core/errors.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {

Mat3 randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Quat q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return q.toRotationMatrix();
}

// Anisotropic layout: 6 fiducials, principal spreads roughly 60, 35, 15 mm, off-origin centroid.
std::vector<Vec3> layout6() {
  return {Vec3(0.080, 0.020, 0.010), Vec3(-0.060, 0.030, -0.015), Vec3(0.010, -0.050, 0.020),
          Vec3(-0.030, -0.020, -0.025), Vec3(0.050, 0.045, -0.005), Vec3(-0.050, -0.025, 0.015)};
}

Vec3 centroidOf(const std::vector<Vec3>& p) {
  Vec3 c = Vec3::Zero();
  for (const Vec3& x : p) c += x;
  return c / static_cast<double>(p.size());
}

std::vector<Vec3> apply(const Mat3& R, const Vec3& t, const std::vector<Vec3>& x) {
  std::vector<Vec3> y;
  for (const Vec3& p : x) y.push_back(R * p + t);
  return y;
}

// Eigen::umeyama on 3xN matrices; returns the 4x4.
Eigen::Matrix4d umeyamaOf(const std::vector<Vec3>& moving, const std::vector<Vec3>& fixed) {
  Eigen::Matrix3Xd src(3, moving.size()), dst(3, fixed.size());
  for (std::size_t i = 0; i < moving.size(); ++i) src.col(i) = moving[i], dst.col(i) = fixed[i];
  return Eigen::umeyama(src, dst, false);
}

double freOf(const Eigen::Matrix4d& T, const std::vector<Vec3>& moving, const std::vector<Vec3>& fixed) {
  double ss = 0.0;
  for (std::size_t i = 0; i < moving.size(); ++i) {
    ss += (fixed[i] - (T.topLeftCorner<3, 3>() * moving[i] + T.topRightCorner<3, 1>())).squaredNorm();
  }
  return std::sqrt(ss / moving.size());
}

}  // namespace

TEST(Registration, ExactRecoveryWithoutNoise) {
  std::mt19937 rng(1);
  const Mat3 R = randomRotation(rng);
  const Vec3 t(0.1, -0.2, 0.3);
  RegistrationProblem P;
  P.moving_points = layout6();
  P.fixed_points = apply(R, t, P.moving_points);
  P.targets = {Vec3(0.2, 0, 0)};
  const RegistrationResult r = registerPoints(P);
  EXPECT_LT((r.T_fixed_moving.rotation() - R).norm(), 1e-12);
  EXPECT_LT((r.T_fixed_moving.translation() - t).norm(), 1e-12);
  EXPECT_LT(r.fre_rms, 1e-12);
  EXPECT_EQ(r.fle_source, FleSource::kEstimatedFromFre);
  EXPECT_LT(r.targets[0].tre_rms, 1e-11);
  EXPECT_FALSE(r.reflection_corrected);
}

TEST(Registration, FreIsTrueRmsAndResidualsAreVectors) {
  // Three fiducials, known residuals: a pure translation fit of symmetric offsets.
  RegistrationProblem P;
  P.moving_points = {Vec3(0, 0, 0), Vec3(0.1, 0, 0), Vec3(0, 0.1, 0), Vec3(0.1, 0.1, 0)};
  P.fixed_points = P.moving_points;
  // +-d along z on alternating corners: the best fit leaves them (a rotation cannot absorb a saddle).
  const double d = 1e-3;
  const double s[4] = {d, -d, -d, d};
  for (int i = 0; i < 4; ++i) P.fixed_points[i].z() += s[i];
  const RegistrationResult r = registerPoints(P);
  EXPECT_NEAR(r.fre_rms, d, 1e-12);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(r.residuals[i].z(), s[i], 1e-12);
  // FLE estimate: sum |r|^2 / (N - 2) = 4 d^2 / 2.
  EXPECT_NEAR(r.fle_rms_estimated, std::sqrt(2.0) * d, 1e-12);
  EXPECT_FALSE(r.warnings.empty());  // a square: near-symmetric layout
}

TEST(Registration, ReflectionGuardGivesProperRotation) {
  // Fixed points are the mirror image of the moving ones: plain SVD (V U^T) returns the reflection.
  RegistrationProblem P;
  P.moving_points = layout6();
  for (const Vec3& x : P.moving_points) P.fixed_points.push_back(Vec3(x.x(), x.y(), -x.z()));
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  const Vec3 cm = centroidOf(P.moving_points), cf = centroidOf(P.fixed_points);
  for (std::size_t i = 0; i < 6; ++i) H += (P.moving_points[i] - cm) * (P.fixed_points[i] - cf).transpose();
  Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  ASSERT_LT((svd.matrixV() * svd.matrixU().transpose()).determinant(), 0.0);  // plain SVD: reflection
  const RegistrationResult r = registerPoints(P);
  EXPECT_TRUE(r.reflection_corrected);
  EXPECT_NEAR(r.T_fixed_moving.rotation().determinant(), 1.0, 1e-12);
  EXPECT_NO_THROW(checkRotation(r.T_fixed_moving.rotation(), "R"));
  // Agrees with Eigen::umeyama (which has the same guard).
  const Eigen::Matrix4d U = umeyamaOf(P.moving_points, P.fixed_points);
  EXPECT_LT((U.topLeftCorner<3, 3>() - r.T_fixed_moving.rotation()).norm(), 1e-9);
}

TEST(Registration, WeightsDownweightAnOutlier) {
  std::mt19937 rng(2);
  const Mat3 R = randomRotation(rng);
  const Vec3 t(0.01, 0.02, 0.03);
  RegistrationProblem P;
  P.moving_points = layout6();
  P.fixed_points = apply(R, t, P.moving_points);
  P.fixed_points[0] += Vec3(0.01, 0, 0);  // a 10 mm blunder
  P.weights = {1e-9, 1, 1, 1, 1, 1};
  const RegistrationResult r = registerPoints(P);
  EXPECT_LT((r.T_fixed_moving.rotation() - R).norm(), 1e-8);
  EXPECT_LT((r.T_fixed_moving.translation() - t).norm(), 1e-9);
  EXPECT_NEAR(r.residuals[0].x(), 0.01, 1e-8);
  // Scaling all weights changes nothing.
  P.weights.assign(6, 3.0);
  const RegistrationResult a = registerPoints(P);
  P.weights.clear();
  const RegistrationResult b = registerPoints(P);
  EXPECT_LT((a.T_fixed_moving.rotation() - b.T_fixed_moving.rotation()).norm(), 1e-12);
  EXPECT_NEAR(a.fle_rms_estimated, b.fle_rms_estimated, 1e-12);
}

TEST(Registration, CovarianceTraceEqualsFwmEq46AndGoesIntoTheTransform) {
  std::mt19937 rng(3);
  const Mat3 R = randomRotation(rng);
  RegistrationProblem P;
  P.moving_points = layout6();
  P.fixed_points = apply(R, Vec3(0.3, 0.1, -0.2), P.moving_points);
  P.fle_rms = 0.3e-3;
  P.targets = {Vec3(0, 0, 0), Vec3(0.15, 0.02, 0.01), Vec3(-0.1, 0.2, 0.3)};
  const RegistrationResult r = registerPoints(P);
  EXPECT_EQ(r.fle_source, FleSource::kCallerRms);
  EXPECT_DOUBLE_EQ(r.fle_rms_used, 0.3e-3);
  for (const TargetError& te : r.targets) {
    EXPECT_NEAR(te.tre_rms, te.tre_rms_fwm, 1e-9 * te.tre_rms);
    const UncertainPoint up = r.T_fixed_moving.transformPoint(te.target_moving, Mat3::Zero());
    EXPECT_LT((up.covariance - te.covariance).norm(), 1e-12 * te.covariance.norm());
  }
  EXPECT_LT((r.T_fixed_moving.covariance() - r.covariance).norm(), 1e-12 * r.covariance.norm());
  // At the centroid eq. 46 gives FLE / sqrt(N).
  EXPECT_NEAR(predictTreRmsFwm(P.moving_points, 0.3e-3, centroidOf(P.moving_points)), 0.3e-3 / std::sqrt(6.0),
              1e-15);
}

TEST(Registration, MonteCarloTreAndFreIsotropic) {
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0.0, 1.0);
  const std::vector<Vec3> x = layout6();
  const double fle = 0.5e-3, sigma = fle / std::sqrt(3.0);
  const Mat3 R = randomRotation(rng);
  const Vec3 t(0.05, -0.1, 0.4);
  RegistrationProblem P;
  P.moving_points = x;
  P.fixed_points = apply(R, t, x);
  P.fle_rms = fle;
  // Targets: near the centroid and 200 mm out along each principal axis.
  const RegistrationResult nominal = registerPoints(P);
  const Vec3 c = centroidOf(x);
  std::vector<Vec3> targets = {c + Vec3(0.002, -0.001, 0.001)};
  for (int k = 0; k < 3; ++k) targets.push_back(c + 0.2 * nominal.principal_axes.col(k));
  P.targets = targets;
  const RegistrationResult pred = registerPoints(P);

  const int K = 6000;
  std::vector<double> tre_ss(targets.size(), 0.0);
  double fre_ss = 0.0, fle_est_ss = 0.0;
  RegistrationProblem Q;
  Q.moving_points = x;
  for (int k = 0; k < K; ++k) {
    Q.fixed_points = P.fixed_points;
    for (Vec3& y : Q.fixed_points) y += sigma * Vec3(noise(rng), noise(rng), noise(rng));
    const RegistrationResult r = registerPoints(Q);
    fre_ss += r.fre_rms * r.fre_rms;
    fle_est_ss += r.fle_rms_estimated * r.fle_rms_estimated;
    for (std::size_t j = 0; j < targets.size(); ++j) {
      tre_ss[j] += (r.T_fixed_moving.transformPoint(targets[j]) - (R * targets[j] + t)).squaredNorm();
    }
  }
  for (std::size_t j = 0; j < targets.size(); ++j) {
    const double sim = std::sqrt(tre_ss[j] / K);
    std::printf("[ MC TRE ] target %zu: predicted %.4f mm, eq46 %.4f mm, simulated %.4f mm (%+.2f %%)\n", j,
                pred.targets[j].tre_rms * 1e3, pred.targets[j].tre_rms_fwm * 1e3, sim * 1e3,
                100.0 * (pred.targets[j].tre_rms / sim - 1.0));
    EXPECT_NEAR(pred.targets[j].tre_rms / sim, 1.0, 0.05) << "target " << j;
  }
  const double fre2 = fre_ss / K, expected = expectedFreSquared(fle, 6);
  std::printf("[ MC FRE ] <FRE^2> simulated %.5g mm^2, (1-2/N) FLE^2 = %.5g mm^2 (%+.2f %%); <FLE_est^2> %.5g mm^2\n",
              fre2 * 1e6, expected * 1e6, 100.0 * (fre2 / expected - 1.0), fle_est_ss / K * 1e6);
  EXPECT_NEAR(fre2 / expected, 1.0, 0.03);
  EXPECT_NEAR(fle_est_ss / K / (fle * fle), 1.0, 0.03);
}

TEST(Registration, MonteCarloAnisotropicSandwichAndMaximumLikelihood) {
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 1.0);
  const std::vector<Vec3> x = layout6();
  const Mat3 R = randomRotation(rng);
  const Vec3 t(-0.05, 0.1, 0.9);
  // Tracker-like FLE: depth (z) three times worse, and fiducial-dependent scale.
  std::vector<Mat3> C, L;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double s = 0.2e-3 * (1.0 + 0.3 * i);
    const Mat3 C_i = Vec3(s * s, s * s, 9 * s * s).asDiagonal();
    C.push_back(C_i);
    L.push_back(C_i.llt().matrixL());
  }
  const Vec3 target = centroidOf(x) + Vec3(0.15, -0.1, 0.05);
  for (const bool ml : {false, true}) {
    RegistrationProblem P;
    P.moving_points = x;
    P.fixed_points = apply(R, t, x);
    P.fle_covariances = C;
    P.targets = {target};
    RegistrationOptions o;
    o.anisotropic_fit = ml;
    const RegistrationResult pred = registerPoints(P, o);
    EXPECT_EQ(pred.fle_source, FleSource::kCallerCovariances);
    EXPECT_TRUE(std::isnan(pred.targets[0].tre_rms_fwm));
    const int K = 4000;
    double ss = 0.0;
    Mat6 cov_sim = Mat6::Zero();
    RegistrationProblem Q = P;
    Q.targets.clear();
    const UncertainTransform T_true(R, t);
    for (int k = 0; k < K; ++k) {
      Q.fixed_points = P.fixed_points;
      for (std::size_t i = 0; i < x.size(); ++i) Q.fixed_points[i] += L[i] * Vec3(noise(rng), noise(rng), noise(rng));
      const RegistrationResult r = registerPoints(Q, o);
      ss += (r.T_fixed_moving.transformPoint(target) - T_true.transformPoint(target)).squaredNorm();
      // eta with T_true = T_est dT(eta): alpha = log(R_est^T R), eps = R_est^T (t - t_est).
      Vec6 eta;
      eta << logSO3(r.T_fixed_moving.rotation().transpose() * R),
          r.T_fixed_moving.rotation().transpose() * (t - r.T_fixed_moving.translation());
      cov_sim += eta * eta.transpose();
    }
    cov_sim /= K;
    const double sim = std::sqrt(ss / K);
    std::printf("[ MC TRE ] anisotropic %s: predicted %.4f mm, simulated %.4f mm (%+.2f %%), |dC|/|C| %.3f\n",
                ml ? "ML fit (H^-1)" : "unweighted fit (sandwich)", pred.targets[0].tre_rms * 1e3, sim * 1e3,
                100.0 * (pred.targets[0].tre_rms / sim - 1.0),
                (cov_sim - pred.covariance).norm() / pred.covariance.norm());
    EXPECT_NEAR(pred.targets[0].tre_rms / sim, 1.0, 0.05);
    EXPECT_LT((cov_sim - pred.covariance).norm() / pred.covariance.norm(), 0.06);
    if (ml) {
      EXPECT_GT(pred.iterations, 0);
    }
  }
}

TEST(Registration, DegenerateAndInvalidInputsAreRefused) {
  RegistrationProblem P;
  P.moving_points = {Vec3(0, 0, 0), Vec3(1, 0, 0)};
  P.fixed_points = P.moving_points;
  EXPECT_THROW(registerPoints(P), DegenerateInputError);  // fewer than 3
  P.moving_points.push_back(Vec3(0, 1, 0));
  EXPECT_THROW(registerPoints(P), InvalidInputError);  // mismatched counts
  P.fixed_points = P.moving_points;
  EXPECT_NO_THROW(registerPoints(P));
  P.fixed_points[1].x() = std::nan("");
  EXPECT_THROW(registerPoints(P), InvalidInputError);  // NaN
  P.fixed_points = P.moving_points;
  P.weights = {1, -1, 1};
  EXPECT_THROW(registerPoints(P), InvalidInputError);
  P.weights = {1, 1};
  EXPECT_THROW(registerPoints(P), InvalidInputError);
  P.weights.clear();
  P.fle_rms = -1.0;
  EXPECT_THROW(registerPoints(P), InvalidInputError);
  P.fle_rms.reset();
  P.fle_covariances = {Mat3::Identity(), Mat3::Identity(), -Mat3::Identity()};
  EXPECT_THROW(registerPoints(P), InvalidInputError);
  P.fle_covariances.clear();
  // Collinear (with a tiny off-line perturbation below the limit) and coincident.
  P.moving_points = {Vec3(0, 0, 0), Vec3(0.05, 1e-7, 0), Vec3(0.1, 0, 0), Vec3(0.15, 0, 1e-7)};
  P.fixed_points = P.moving_points;
  try {
    registerPoints(P);
    ADD_FAILURE() << "collinear fiducials accepted";
  } catch (const DegenerateInputError& e) {
    EXPECT_NE(std::string(e.what()).find("collinear"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("limit 0.0001"), std::string::npos) << e.what();
  }
  P.moving_points.assign(4, Vec3(0.1, 0.2, 0.3));
  P.fixed_points = P.moving_points;
  EXPECT_THROW(registerPoints(P), DegenerateInputError);
  // Collinear on the fixed side only.
  P.moving_points = layout6();
  P.fixed_points.clear();
  for (int i = 0; i < 6; ++i) P.fixed_points.push_back(Vec3(0.01 * i, 0, 0));
  EXPECT_THROW(registerPoints(P), DegenerateInputError);
  EXPECT_THROW(predictTreRmsFwm({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0)}, 1e-3, Vec3::Zero()),
               DegenerateInputError);
}

// ---- real data -------------------------------------------------------------------------------------------

namespace {
// Rows of numbers from a CSV with '#' comments; values in mm converted to m for the listed columns.
std::vector<std::vector<double>> readCsv(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << "cannot open " << path;
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    for (char& ch : line)
      if (ch == ',') ch = ' ';
    std::istringstream s(line);
    std::vector<double> row;
    double v;
    while (s >> v) row.push_back(v);
    rows.push_back(row);
  }
  return rows;
}
}  // namespace

TEST(RegistrationRealData, BardFiducialsMatchUmeyama) {
  const auto rows = readCsv(std::string(SURGNAV_SHARED_DATA_DIR) + "/sksurgery_bard/sksurgerycore_BARD_fiducials.csv");
  ASSERT_EQ(rows.size(), 4u);
  RegistrationProblem P;
  for (const auto& r : rows) {
    P.moving_points.push_back(1e-3 * Vec3(r[1], r[2], r[3]));  // CT
    P.fixed_points.push_back(1e-3 * Vec3(r[4], r[5], r[6]));   // world (tracked pointer)
  }
  P.targets = {centroidOf(P.moving_points)};
  const RegistrationResult res = registerPoints(P);
  const Eigen::Matrix4d U = umeyamaOf(P.moving_points, P.fixed_points);
  const double fre_independent = freOf(U, P.moving_points, P.fixed_points);
  std::printf("[ BARD   ] FRE %.4f mm (umeyama %.4f mm), FLE est %.4f mm, TRE at centroid %.4f mm, reflection "
              "guard %s\n",
              res.fre_rms * 1e3, fre_independent * 1e3, res.fle_rms_estimated * 1e3, res.targets[0].tre_rms * 1e3,
              res.reflection_corrected ? "used" : "not needed");
  EXPECT_NEAR(res.fre_rms, fre_independent, 1e-9);
  EXPECT_LT((U.topLeftCorner<3, 3>() - res.T_fixed_moving.rotation()).norm(), 1e-9);
  EXPECT_LT((U.topRightCorner<3, 1>() - res.T_fixed_moving.translation()).norm(), 1e-9);
  EXPECT_NEAR(res.T_fixed_moving.rotation().determinant(), 1.0, 1e-12);
  // Hand check of the FRE definition from the residual vectors.
  double ss = 0.0;
  for (const Vec3& r : res.residuals) ss += r.squaredNorm();
  EXPECT_NEAR(res.fre_rms, std::sqrt(ss / 4.0), 1e-15);
  EXPECT_LT(res.fre_rms, 0.01);  // a real, imperfect registration, but well under 10 mm
}

TEST(RegistrationRealData, PlusLandmarkPairsRegisterWithSmallFre) {
  const auto rows =
      readCsv(std::string(SURGNAV_SHARED_DATA_DIR) + "/plus_landmarks/landmark_point_pairs_derived.csv");
  ASSERT_EQ(rows.size(), 8u);
  RegistrationProblem P;
  for (const auto& r : rows) {
    P.moving_points.push_back(1e-3 * Vec3(r[1], r[2], r[3]));  // phantom
    P.fixed_points.push_back(1e-3 * Vec3(r[4], r[5], r[6]));   // reference
  }
  P.targets = {centroidOf(P.moving_points), Vec3(0.2, 0.02, 0.01)};
  const RegistrationResult res = registerPoints(P);
  const Eigen::Matrix4d U = umeyamaOf(P.moving_points, P.fixed_points);
  std::printf("[ PLUS   ] FRE %.4f mm (umeyama %.4f mm), FLE est %.4f mm, TRE centroid %.4f mm, at 200 mm %.4f mm\n",
              res.fre_rms * 1e3, freOf(U, P.moving_points, P.fixed_points) * 1e3, res.fle_rms_estimated * 1e3,
              res.targets[0].tre_rms * 1e3, res.targets[1].tre_rms * 1e3);
  EXPECT_NEAR(res.fre_rms, freOf(U, P.moving_points, P.fixed_points), 1e-9);
  EXPECT_LT((U.topLeftCorner<3, 3>() - res.T_fixed_moving.rotation()).norm(), 1e-9);
  EXPECT_LT(res.fre_rms, 2e-3);
  EXPECT_GT(res.fre_rms, 1e-6);  // real data has noise
}

namespace {
// Minimal reader of the PLUS MetaImage sequence header: per frame the 4x4 (mm) of the named transform and its
// status. Returns false for a frame whose transform is missing or not OK.
struct PlusFrames {
  std::vector<Eigen::Matrix4d> ref_to_tracker, stylus_to_tracker;
  std::vector<bool> ok;
};

PlusFrames readPlusSequence(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  PlusFrames out;
  std::string line;
  auto frameIndex = [](const std::string& key) { return std::stoi(key.substr(9, 4)); };  // Seq_FrameNNNN_
  while (std::getline(f, line)) {
    if (line.rfind("Seq_Frame", 0) != 0) continue;
    const std::size_t eq = line.find('=');
    std::string key = line.substr(0, eq);
    key.erase(key.find_last_not_of(' ') + 1);
    const std::string value = line.substr(eq + 1);
    const int i = frameIndex(key);
    if (static_cast<int>(out.ok.size()) <= i) {
      out.ok.resize(i + 1, true);
      out.ref_to_tracker.resize(i + 1, Eigen::Matrix4d::Zero());
      out.stylus_to_tracker.resize(i + 1, Eigen::Matrix4d::Zero());
    }
    const std::string field = key.substr(14);
    if (field == "ReferenceToTrackerTransform" || field == "StylusToTrackerTransform") {
      std::istringstream s(value);
      Eigen::Matrix4d M;
      for (int k = 0; k < 16; ++k) s >> M(k / 4, k % 4);
      (field[0] == 'R' ? out.ref_to_tracker : out.stylus_to_tracker)[i] = M;
    } else if (field.find("TransformStatus") != std::string::npos && value.find("OK") == std::string::npos) {
      out.ok[i] = false;
    }
  }
  return out;
}
}  // namespace

TEST(RegistrationRealData, PlusRecordingEndToEnd) {
  // From the raw recording: StylusTip in Reference = inv(ReferenceToTracker) StylusToTracker StylusTipToStylus,
  // averaged over each landmark's still window (frame ranges of the derived file), then registered to the
  // phantom landmarks of the PLUS configuration. Cross-checked against the derived pairs and Eigen::umeyama.
  const std::string dir = std::string(SURGNAV_SHARED_DATA_DIR) + "/plus_landmarks/";
  const PlusFrames frames = readPlusSequence(dir + "EightLandmarkPointsTrackedForPhantomRegistration.igs.mha");
  ASSERT_EQ(frames.ok.size(), 1000u);
  // StylusTipToStylus translation from PlusDeviceSet_fCal_Sim_RecordPhantomLandmarks.xml (mm).
  const Eigen::Vector4d tip_stylus(108.565, 7.77385, 2.5389, 1.0);
  const auto rows = readCsv(dir + "landmark_point_pairs_derived.csv");
  ASSERT_EQ(rows.size(), 8u);
  RegistrationProblem P;
  double worst_pair_diff = 0.0;
  for (const auto& r : rows) {
    Eigen::Vector4d sum = Eigen::Vector4d::Zero();
    int count = 0;
    for (int i = static_cast<int>(r[7]); i <= static_cast<int>(r[8]); ++i) {
      if (!frames.ok[i]) continue;
      sum += frames.ref_to_tracker[i].inverse() * frames.stylus_to_tracker[i] * tip_stylus;
      ++count;
    }
    ASSERT_GT(count, 5);
    const Vec3 tip_ref = 1e-3 * (sum / count).head<3>();
    worst_pair_diff = std::max(worst_pair_diff, (tip_ref - 1e-3 * Vec3(r[4], r[5], r[6])).norm());
    P.moving_points.push_back(1e-3 * Vec3(r[1], r[2], r[3]));
    P.fixed_points.push_back(tip_ref);
  }
  const RegistrationResult res = registerPoints(P);
  const Eigen::Matrix4d U = umeyamaOf(P.moving_points, P.fixed_points);
  std::printf("[ PLUS   ] end to end: FRE %.4f mm (umeyama %.4f mm); collected pairs within %.4f mm of the "
              "derived ones\n",
              res.fre_rms * 1e3, freOf(U, P.moving_points, P.fixed_points) * 1e3, worst_pair_diff * 1e3);
  // The derived file's detector averages its own window (not exactly these frames): same divot, within 1 mm.
  EXPECT_LT(worst_pair_diff, 1e-3);
  EXPECT_NEAR(res.fre_rms, freOf(U, P.moving_points, P.fixed_points), 1e-9);
  EXPECT_LT(res.fre_rms, 2e-3);
}
