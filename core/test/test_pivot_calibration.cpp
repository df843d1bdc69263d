// Pivot calibration: analytic cases, dense-SVD cross-check, Monte Carlo covariance, outliers, gates, real data.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "surgnav/core/errors.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {

const Vec3 kTip(0.01, -0.005, 0.16);    // tool frame, m
const Vec3 kPost(0.05, 0.10, -1.20);    // tracker frame, m

// N poses about the pivot: R_k = Exp(w_k) R0, w_k uniform in +-half_range (rad) per axis (axis_mask selects
// which axes rotate), p_k = post - R_k tip + noise.
std::vector<RigidPose> makePoses(std::mt19937& rng, int n, double half_range, double noise_sigma,
                                const Vec3& axis_mask = Vec3::Ones()) {
  std::uniform_real_distribution<double> u(-half_range, half_range);
  std::normal_distribution<double> g(0.0, noise_sigma > 0 ? noise_sigma : 1.0);
  const Mat3 R0 = rodrigues(Vec3(1, 2, 3), 2.0);
  std::vector<RigidPose> poses;
  for (int k = 0; k < n; ++k) {
    const Vec3 w(u(rng), u(rng), u(rng));
    RigidPose P;
    P.R = expSO3(w.cwiseProduct(axis_mask)) * R0;
    P.t = kPost - P.R * kTip;
    if (noise_sigma > 0) P.t += Vec3(g(rng), g(rng), g(rng));
    poses.push_back(P);
  }
  return poses;
}

// Independent solution: dense SVD of the stacked 3N x 6 system [R_k -I][tip; post] = -p_k.
Eigen::Matrix<double, 6, 1> denseSvdSolve(const std::vector<RigidPose>& poses, const std::vector<bool>& used,
                                          double* cond = nullptr) {
  int n = 0;
  for (bool b : used) n += b;
  Eigen::MatrixXd A(3 * n, 6);
  Eigen::VectorXd c(3 * n);
  int row = 0;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    if (!used[k]) continue;
    A.block<3, 3>(row, 0) = orthonormalizeSvd(poses[k].R);
    A.block<3, 3>(row, 3) = -Mat3::Identity();
    c.segment<3>(row) = -poses[k].t;
    row += 3;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  if (cond) *cond = svd.singularValues()(0) / svd.singularValues()(5);
  return svd.solve(c);
}

std::vector<RigidPose> readIgstk(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  std::vector<RigidPose> poses;
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    for (char& ch : line)
      if (ch == ',') ch = ' ';
    std::istringstream s(line);
    double tx, ty, tz, qx, qy, qz, qw;
    s >> tx >> ty >> tz >> qx >> qy >> qz >> qw;
    RigidPose P;
    Quat q = quaternionFromXyzw(qx, qy, qz, qw);
    q.normalize();  // 6-digit quaternions
    P.R = q.toRotationMatrix();
    P.t = 1e-3 * Vec3(tx, ty, tz);
    poses.push_back(P);
  }
  return poses;
}

std::vector<RigidPose> readMatrices(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  std::vector<RigidPose> poses;
  Eigen::Matrix4d M;
  while (true) {
    for (int i = 0; i < 16; ++i)
      if (!(f >> M(i / 4, i % 4))) return poses;
    RigidPose P;
    P.R = M.topLeftCorner<3, 3>();
    P.t = 1e-3 * M.topRightCorner<3, 1>();
    poses.push_back(P);
  }
}

// chi2inv(0.99, 3): the 99 % bound of doc/conventions.md section 4 is sqrt(kChi2Inv99_3 * lambda_max(Sigma)).
constexpr double kChi2Inv99_3 = 11.344867;

double bound99(const Mat3& cov) {
  return std::sqrt(kChi2Inv99_3 * Eigen::SelfAdjointEigenSolver<Mat3>(cov).eigenvalues().maxCoeff());
}

// Adds an error of magnitude `magnitude` (m) in a random direction to pose k's position.
void corrupt(RigidPose& P, double magnitude, std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  P.t += magnitude * Vec3(g(rng), g(rng), g(rng)).normalized();
}

}  // namespace

TEST(PivotCalibration, ExactPosesGiveExactTipAndPivot) {
  std::mt19937 rng(10);
  const auto poses = makePoses(rng, 30, 0.4, 0.0);
  const PivotCalibrationResult r = pivotCalibration(poses);
  EXPECT_LT((r.tip_offset - kTip).norm(), 1e-12);
  EXPECT_LT((r.pivot_point - kPost).norm(), 1e-12);
  EXPECT_LT(r.residual_rms, 1e-12);
  EXPECT_EQ(r.poses_used, 30);
  EXPECT_EQ(r.poses_rejected, 0);
  EXPECT_GT(r.angular_spread, 0.4);
}

TEST(PivotCalibration, MatchesDenseSvdAndReportsHonestStatistics) {
  std::mt19937 rng(11);
  const auto poses = makePoses(rng, 40, 0.35, 0.3e-3);
  PivotCalibrationOptions o;
  o.reject_outliers = false;
  const PivotCalibrationResult r = pivotCalibration(poses, o);
  double cond = 0;
  const auto x = denseSvdSolve(poses, std::vector<bool>(poses.size(), true), &cond);
  EXPECT_LT((r.tip_offset - x.head<3>()).norm(), 1e-12);
  EXPECT_LT((r.pivot_point - x.tail<3>()).norm(), 1e-12);
  EXPECT_NEAR(r.condition_number, cond, 1e-9 * cond);
  // Statistics by hand.
  double ss = 0;
  Vec3 ss_axes = Vec3::Zero();
  Eigen::MatrixXd A(3 * poses.size(), 6);
  for (std::size_t k = 0; k < poses.size(); ++k) {
    const Vec3 res = poses[k].R * r.tip_offset + poses[k].t - r.pivot_point;
    ss += res.squaredNorm();
    ss_axes += res.cwiseAbs2();
    EXPECT_NEAR(r.residual_distances[k], res.norm(), 1e-15);
    A.block<3, 3>(3 * k, 0) = poses[k].R;
    A.block<3, 3>(3 * k, 3) = -Mat3::Identity();
  }
  const double n = poses.size();
  EXPECT_NEAR(r.residual_rms, std::sqrt(ss / n), 1e-15);
  EXPECT_NEAR(r.residual_rms_component, std::sqrt(ss / (3 * n)), 1e-15);
  EXPECT_LT((r.residual_rms_axes - (ss_axes / n).cwiseSqrt()).norm(), 1e-15);
  const Mat6 cov = ss / (3 * n - 6) * (A.transpose() * A).inverse();
  EXPECT_LT((r.covariance - cov).norm(), 1e-9 * cov.norm());
  // Tip edge carries the tip covariance.
  const UncertainTransform T_tool_tip = tipTransform(r);
  EXPECT_LT((T_tool_tip.translation() - r.tip_offset).norm(), 0.0 + 1e-15);
  const UncertainPoint tip = T_tool_tip.transformPoint(Vec3::Zero(), Mat3::Zero());
  EXPECT_LT((tip.covariance - r.tip_covariance).norm(), 1e-12 * r.tip_covariance.norm());
  EXPECT_TRUE((T_tool_tip.covariance().topLeftCorner<3, 3>().isZero(0.0)));
}

TEST(PivotCalibration, MonteCarloTipCovariance) {
  std::mt19937 rng(12);
  const double sigma = 0.25e-3 / std::sqrt(3.0);  // Polaris-class 0.25 mm RMS
  const int K = 1500;
  Mat3 pred = Mat3::Zero(), scatter = Mat3::Zero();
  Vec3 mean = Vec3::Zero();
  std::vector<Vec3> tips;
  // Fixed pose geometry, fresh noise each run.
  std::mt19937 geo(13);
  const auto clean = makePoses(geo, 60, 0.3, 0.0);
  std::normal_distribution<double> g(0.0, sigma);
  for (int k = 0; k < K; ++k) {
    auto poses = clean;
    for (RigidPose& P : poses) P.t += Vec3(g(rng), g(rng), g(rng));
    const PivotCalibrationResult r = pivotCalibration(poses);
    pred += r.tip_covariance;
    tips.push_back(r.tip_offset);
    mean += r.tip_offset;
  }
  pred /= K;
  mean /= K;
  for (const Vec3& t : tips) scatter += (t - mean) * (t - mean).transpose();
  scatter /= (K - 1);
  const double rms_pred = std::sqrt(pred.trace()), rms_sim = std::sqrt(scatter.trace());
  std::printf("[ MC PIV ] tip RMS predicted %.4f mm, simulated %.4f mm (%+.2f %%); bias %.2e mm\n", rms_pred * 1e3,
              rms_sim * 1e3, 100 * (rms_pred / rms_sim - 1), (mean - kTip).norm() * 1e3);
  EXPECT_NEAR(rms_pred / rms_sim, 1.0, 0.10);
  EXPECT_LT((pred - scatter).norm() / scatter.norm(), 0.15);
}

TEST(PivotCalibration, OutliersAreRejectedIteratively) {
  std::mt19937 rng(14);
  auto poses = makePoses(rng, 50, 0.3, 0.2e-3);
  poses[3].t += Vec3(0.02, 0, 0);
  poses[17].t += Vec3(0, -0.01, 0.005);
  poses[40].t += Vec3(0.004, 0.004, 0);
  const PivotCalibrationResult r = pivotCalibration(poses);
  EXPECT_FALSE(r.used[3]);
  EXPECT_FALSE(r.used[17]);
  EXPECT_FALSE(r.used[40]);
  EXPECT_GE(r.poses_rejected, 3);
  EXPECT_LE(r.poses_rejected, 5);
  EXPECT_GE(r.outlier_iterations, 1);
  EXPECT_LT((r.tip_offset - kTip).norm(), 1e-3);
  EXPECT_LT(r.residual_rms, 0.6e-3);
  PivotCalibrationOptions o;
  o.reject_outliers = false;
  const PivotCalibrationResult raw = pivotCalibration(poses, o);
  EXPECT_EQ(raw.poses_rejected, 0);
  EXPECT_GT(raw.residual_rms, 2e-3);
  // Bounded iterations.
  o.reject_outliers = true;
  o.max_outlier_iterations = 1;
  EXPECT_LE(pivotCalibration(poses, o).outlier_iterations, 1);
}

TEST(PivotCalibration, DegenerateAndInvalidSetsAreRefused) {
  std::mt19937 rng(15);
  // Static: one orientation repeated (small translation noise only).
  auto poses = makePoses(rng, 30, 0.0, 0.1e-3);
  try {
    pivotCalibration(poses);
    ADD_FAILURE() << "static set accepted";
  } catch (const DegenerateInputError& e) {
    EXPECT_NE(std::string(e.what()).find("angular spread"), std::string::npos) << e.what();
  }
  // Near-static: +-3 deg.
  EXPECT_THROW(pivotCalibration(makePoses(rng, 30, 3.0 * M_PI / 180, 0.1e-3)), DegenerateInputError);
  // Rotation about a single axis only (40 deg spread): the tip along that axis is undetermined.
  try {
    pivotCalibration(makePoses(rng, 30, 0.35, 0.1e-3, Vec3(0, 0, 1)));
    ADD_FAILURE() << "single-axis set accepted";
  } catch (const DegenerateInputError& e) {
    EXPECT_NE(std::string(e.what()).find("condition number"), std::string::npos) << e.what();
  }
  // Too few poses.
  EXPECT_THROW(pivotCalibration(makePoses(rng, 9, 0.4, 0.1e-3)), DegenerateInputError);
  // NaN and a non-rotation.
  poses = makePoses(rng, 20, 0.4, 0.1e-3);
  poses[5].t.x() = std::nan("");
  EXPECT_THROW(pivotCalibration(poses), InvalidInputError);
  poses = makePoses(rng, 20, 0.4, 0.1e-3);
  poses[2].R *= 1.1;
  EXPECT_THROW(pivotCalibration(poses), InvalidInputError);
  poses[2].R = -Mat3::Identity();
  EXPECT_THROW(pivotCalibration(poses), InvalidInputError);
  // Gate is configurable.
  PivotCalibrationOptions o;
  o.min_angular_spread = 0.0;
  o.max_condition_number = 1e12;
  EXPECT_NO_THROW(pivotCalibration(makePoses(rng, 30, 3.0 * M_PI / 180, 0.1e-3), o));
}

TEST(PivotCalibrationRealData, IgstkDegenerateSetIsRefused) {
  const auto poses =
      readIgstk(std::string(SURGNAV_SHARED_DATA_DIR) + "/igstk_pivot/IGSTK_PivotCalibration_degenerate_30.csv");
  ASSERT_EQ(poses.size(), 30u);
  try {
    pivotCalibration(poses);
    ADD_FAILURE() << "IGSTK degenerate set accepted";
  } catch (const DegenerateInputError& e) {
    std::printf("[ IGSTK  ] degenerate_30 refused: %s\n", e.what());
  }
}

TEST(PivotCalibrationRealData, IgstkValidSet) {
  const auto poses =
      readIgstk(std::string(SURGNAV_SHARED_DATA_DIR) + "/igstk_pivot/IGSTK_PivotCalibration_valid_600.csv");
  ASSERT_EQ(poses.size(), 600u);
  const PivotCalibrationResult r = pivotCalibration(poses);
  const auto x = denseSvdSolve(poses, r.used);
  std::printf("[ IGSTK  ] valid_600: tip (%.3f %.3f %.3f) mm, pivot (%.3f %.3f %.3f) mm, residual RMS %.4f mm, "
              "tip sd %.4f mm, cond %.2f, spread %.2f deg, used %d rejected %d\n",
              r.tip_offset.x() * 1e3, r.tip_offset.y() * 1e3, r.tip_offset.z() * 1e3, r.pivot_point.x() * 1e3,
              r.pivot_point.y() * 1e3, r.pivot_point.z() * 1e3, r.residual_rms * 1e3,
              std::sqrt(r.tip_covariance.trace()) * 1e3, r.condition_number, r.angular_spread * 180 / M_PI,
              r.poses_used, r.poses_rejected);
  EXPECT_LT((r.tip_offset - x.head<3>()).norm(), 1e-9);
  EXPECT_LT(r.residual_rms, 2e-3);
  EXPECT_GT(r.poses_used, 500);
}

TEST(PivotCalibrationRealData, SksurgeryPivotIsPlausible) {
  const auto poses = readMatrices(std::string(SURGNAV_SHARED_DATA_DIR) + "/sksurgery_pivot/tool_to_tracker_1151.txt");
  ASSERT_EQ(poses.size(), 1151u);
  const PivotCalibrationResult r = pivotCalibration(poses);
  const auto x = denseSvdSolve(poses, r.used);
  std::printf("[ SKSURG ] tip (%.3f %.3f %.3f) mm |%.2f| mm, pivot (%.3f %.3f %.3f) mm, residual RMS %.4f mm "
              "(per axis %.4f %.4f %.4f), tip sd %.4f mm, cond %.2f, spread %.2f deg, used %d rejected %d\n",
              r.tip_offset.x() * 1e3, r.tip_offset.y() * 1e3, r.tip_offset.z() * 1e3, r.tip_offset.norm() * 1e3,
              r.pivot_point.x() * 1e3, r.pivot_point.y() * 1e3, r.pivot_point.z() * 1e3, r.residual_rms * 1e3,
              r.residual_rms_axes.x() * 1e3, r.residual_rms_axes.y() * 1e3, r.residual_rms_axes.z() * 1e3,
              std::sqrt(r.tip_covariance.trace()) * 1e3, r.condition_number, r.angular_spread * 180 / M_PI,
              r.poses_used, r.poses_rejected);
  EXPECT_LT((r.tip_offset - x.head<3>()).norm(), 1e-9);
  EXPECT_LT((r.pivot_point - x.tail<3>()).norm(), 1e-9);
  // Physically plausible: a hand-held pointer (tip 5-50 cm from the marker origin; this one is long, ~0.4 m,
  // so marker-orientation noise of ~3 mrad alone moves the tip by ~1 mm), a per-component residual below
  // 2 mm (the RMS distance, sqrt(3) times larger, below 3 mm), a sub-mm predicted tip error, and a spread in
  // tens of degrees (ours is the max pairwise angle; the README's "about 31 degrees" is measured otherwise).
  EXPECT_GT(r.tip_offset.norm(), 0.05);
  EXPECT_LT(r.tip_offset.norm(), 0.5);
  EXPECT_LT(r.residual_rms_component, 2e-3);
  EXPECT_LT(r.residual_rms, 3e-3);
  EXPECT_LT(std::sqrt(r.tip_covariance.trace()), 1e-3);
  EXPECT_GT(r.angular_spread * 180 / M_PI, 20.0);
  EXPECT_LT(r.angular_spread * 180 / M_PI, 60.0);
  EXPECT_GT(r.poses_used, 1000);
}

TEST(PivotCalibrationOutliers, Chi3MedianIsTheMedian) {
  const double m = chi3Median();
  // chi-square(3) median 2.365974 (tables); chi_3 CDF at m is 1/2.
  EXPECT_NEAR(m * m, 2.365974, 1e-6);
  EXPECT_NEAR(std::erf(m / std::sqrt(2.0)) - std::sqrt(2.0 / M_PI) * m * std::exp(-0.5 * m * m), 0.5, 1e-14);
  // The sample median of |N(0, I_3)| (2e5 draws; sd of the median about 0.002).
  std::mt19937 rng(40);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> d(200000);
  for (double& x : d) x = Vec3(g(rng), g(rng), g(rng)).norm();
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  EXPECT_NEAR(d[d.size() / 2], m, 0.01);
}

TEST(PivotCalibrationOutliers, StandardizedResidualIsTheLeaveOneOutProduct) {
  // For least squares the deleted residual of pose k (against the fit without k) is (I - H_kk)^-1 r_k, so
  // s_k^2 = r_k^T (I - H_kk)^-1 r_k = r_k . r_(k): checked against real leave-one-out refits.
  std::mt19937 rng(41);
  const auto poses = makePoses(rng, 12, 0.35, 0.2e-3);
  PivotCalibrationOptions o;
  o.reject_outliers = false;
  o.min_poses = 5;
  const PivotCalibrationResult r = pivotCalibration(poses, o);
  for (std::size_t k = 0; k < poses.size(); ++k) {
    std::vector<RigidPose> others = poses;
    others.erase(others.begin() + k);
    const PivotCalibrationResult loo = pivotCalibration(others, o);
    const Vec3 r_k = poses[k].R * r.tip_offset + poses[k].t - r.pivot_point;
    const Vec3 r_del = poses[k].R * loo.tip_offset + poses[k].t - loo.pivot_point;
    const double s = r.standardized_residuals[k];
    EXPECT_NEAR(s * s, r_k.dot(r_del), 1e-9 * s * s) << "pose " << k;
    EXPECT_GE(s, r.residual_distances[k]) << "pose " << k;  // (I - H_kk)^-1 >= I
  }
  EXPECT_GT(r.max_leverage, 0.0);
  EXPECT_LT(r.max_leverage, 1.0);
}

TEST(PivotCalibrationOutliers, OldRmsGateCouldNotFireAtTenPoses) {
  // Why the gate changed: |r_k| <= sqrt(N) residual_rms for every pose, so "|r_k| > 3 residual_rms" cannot
  // fire above sqrt(10) = 3.16 at N = 10 whatever the outlier. The brief's case: 0.2 mm noise, 200 mm outlier.
  std::mt19937 rng(42);
  auto poses = makePoses(rng, 10, 0.35, 0.2e-3);
  corrupt(poses[4], 0.2, rng);
  PivotCalibrationOptions o;
  o.reject_outliers = false;
  const PivotCalibrationResult raw = pivotCalibration(poses, o);
  double worst = 0;
  for (double d : raw.residual_distances) worst = std::max(worst, d / raw.residual_rms);
  EXPECT_LE(worst, std::sqrt(10.0) + 1e-12);
  EXPECT_GT((raw.tip_offset - kTip).norm(), 5e-3);  // the unrejected outlier ruins the tip (mm scale)
  // The robust gate finds it with the default options (min_poses 10, min_poses_after_rejection 8): the
  // outlier is rejected and the tip is within its bound.
  const PivotCalibrationResult r = pivotCalibration(poses);
  EXPECT_FALSE(r.used[4]);
  EXPECT_EQ(r.poses_rejected, 1);
  EXPECT_LE((r.tip_offset - kTip).norm(), bound99(r.tip_covariance));
  // Losing more poses than min_poses_after_rejection allows is refused, and the message says why.
  o.reject_outliers = true;
  o.min_poses_after_rejection = 10;
  try {
    pivotCalibration(poses, o);
    ADD_FAILURE() << "9 poses left after rejection accepted with min_poses_after_rejection 10";
  } catch (const DegenerateInputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("9 left after outlier rejection"), std::string::npos) << msg;
    EXPECT_NE(msg.find("1 of 10 rejected"), std::string::npos) << msg;
  }
}

TEST(PivotCalibrationOutliers, OutlierMatrixSmallN) {
  // One outlier at N = 10, 12, 15, 30 and two or three at N = 30, magnitudes 8 sigma .. 1000 sigma (0.2 mm
  // noise: 1.6 mm .. 200 mm) added to the same noisy poses. Detection is certain only well above the gate of
  // 5.2 sigma (see the header: at N = 10 an 8 sigma outlier is found in 68 % of the sets, one of 12 sigma in
  // 97 %, 20 sigma and more in >= 99.8 %), so "rejected" is asserted from 20 sigma at N = 10 and 12 sigma
  // otherwise (8 sigma too at N = 30); the tip must be inside its 99 % bound in every case.
  const double sigma = 0.2e-3;
  struct Case {
    int n, outliers;
  };
  for (const Case c : {Case{10, 1}, Case{12, 1}, Case{15, 1}, Case{30, 1}, Case{30, 2}, Case{30, 3}}) {
    std::mt19937 rng(500 + 10 * c.n + c.outliers);
    const auto clean = makePoses(rng, c.n, 0.35, sigma);
    std::vector<int> bad;
    for (int j = 0; j < c.outliers; ++j) bad.push_back(1 + 4 * j);
    PivotCalibrationOptions o;  // the defaults: an N = 10 set may lose up to two poses
    for (const double mag : {8.0, 12.0, 20.0, 50.0, 100.0, 1000.0}) {
      auto poses = clean;
      std::mt19937 dir(7);
      for (int k : bad) corrupt(poses[k], mag * sigma, dir);
      const PivotCalibrationResult r = pivotCalibration(poses, o);
      int found = 0;
      for (int k : bad) found += !r.used[k];
      const double err = (r.tip_offset - kTip).norm(), b = bound99(r.tip_covariance);
      std::printf("[ PIV OUT] N %2d, %d outlier(s) of %6.0f sigma: %d rejected (%d in all), tip error %.3f mm, "
                  "99%% bound %.3f mm\n", c.n, c.outliers, mag, found, r.poses_rejected, err * 1e3, b * 1e3);
      EXPECT_LE(err, b) << "N " << c.n << ", " << mag << " sigma";
      const double certain = c.n == 10 ? 20.0 : (c.n == 30 ? 8.0 : 12.0);
      if (mag < certain) continue;
      EXPECT_EQ(found, c.outliers) << "N " << c.n << ", " << mag << " sigma";
      EXPECT_EQ(r.poses_rejected, c.outliers) << "N " << c.n << ", " << mag << " sigma";
      // Then the result is the plain fit of the good poses.
      std::vector<RigidPose> good;
      for (std::size_t k = 0; k < poses.size(); ++k)
        if (r.used[k]) good.push_back(poses[k]);
      PivotCalibrationOptions plain = o;
      plain.reject_outliers = false;
      plain.min_poses = static_cast<int>(good.size());
      const PivotCalibrationResult g = pivotCalibration(good, plain);
      EXPECT_LT((r.tip_offset - g.tip_offset).norm(), 1e-12);
      EXPECT_LT((r.tip_covariance - g.tip_covariance).norm(), 1e-9 * g.tip_covariance.norm());
    }
  }
}

TEST(PivotCalibrationOutliers, DetectionRatesSmallN) {
  // Monte Carlo detection rate of one outlier (random direction) against the simulated rates of the header.
  const double sigma = 0.2e-3;
  PivotCalibrationOptions o;
  o.min_poses = 6;
  struct Case {
    int n;
    double mag, min_rate;
  };
  for (const Case c : {Case{10, 8, 0.60}, Case{10, 12, 0.94}, Case{10, 20, 0.99}, Case{10, 1000, 0.99},
                       Case{15, 8, 0.85}, Case{30, 8, 0.97}}) {
    std::mt19937 rng(600 + c.n + static_cast<int>(c.mag));
    const int trials = 2000;
    int found = 0, beyond = 0;
    for (int t = 0; t < trials; ++t) {
      auto poses = makePoses(rng, c.n, 0.35, sigma);
      corrupt(poses[0], c.mag * sigma, rng);
      const PivotCalibrationResult r = pivotCalibration(poses, o);
      found += !r.used[0];
      beyond += (r.tip_offset - kTip).norm() > bound99(r.tip_covariance);
    }
    const double rate = static_cast<double>(found) / trials, out = static_cast<double>(beyond) / trials;
    std::printf("[ PIV OUT] N %2d, %5.0f sigma: detected %.4f (limit %.2f), tip beyond 99%% bound %.4f\n", c.n,
                c.mag, rate, c.min_rate, out);
    EXPECT_GE(rate, c.min_rate) << "N " << c.n << ", " << c.mag << " sigma";
    EXPECT_LT(out, 0.03) << "N " << c.n << ", " << c.mag << " sigma";  // 1 % expected, sigma_hat noise adds
  }
}

TEST(PivotCalibrationOutliers, CleanDataFalseRejectionRate) {
  // Clean Gaussian data (0.2 mm per component): the share of good poses rejected stays below 5e-4 (header:
  // <= 2e-4 measured) and the share of sets losing any pose below 1 % (header: <= 0.6 %, 0.6 % at N = 1000,
  // where the per-pose rate is the known-sigma 5.9e-6); robust_sigma estimates sigma.
  const double sigma = 0.2e-3;
  PivotCalibrationOptions o;
  o.min_poses = 6;
  struct Case {
    int n, sets;
  };
  for (const Case c : {Case{10, 10000}, Case{12, 5000}, Case{30, 3000}, Case{100, 1000}, Case{1000, 300}}) {
    std::mt19937 rng(700 + c.n);
    long rejected = 0, sets_hit = 0;
    double sigma_sum = 0;
    for (int t = 0; t < c.sets; ++t) {
      const PivotCalibrationResult r = pivotCalibration(makePoses(rng, c.n, 0.35, sigma), o);
      rejected += r.poses_rejected;
      sets_hit += r.poses_rejected > 0;
      sigma_sum += r.robust_sigma;
    }
    const double per_pose = static_cast<double>(rejected) / (static_cast<double>(c.sets) * c.n);
    const double per_set = static_cast<double>(sets_hit) / c.sets, sigma_mean = sigma_sum / c.sets;
    std::printf("[ PIV FR ] N %4d, %5d clean sets: per-pose false rejection %.2e, sets with any %.4f, mean "
                "robust sigma %.4f mm\n", c.n, c.sets, per_pose, per_set, sigma_mean * 1e3);
    EXPECT_LT(per_pose, 5e-4) << "N " << c.n;
    EXPECT_LT(per_set, c.n == 1000 ? 0.02 : 0.01) << "N " << c.n;  // 300 sets at N = 1000: expect ~2
    EXPECT_NEAR(sigma_mean / sigma, 1.0, 0.05) << "N " << c.n;
  }
}
