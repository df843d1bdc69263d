// Pivot calibration: analytic cases, dense-SVD cross-check, Monte Carlo covariance, outliers, gates, real data.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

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
std::vector<ToolPose> makePoses(std::mt19937& rng, int n, double half_range, double noise_sigma,
                                const Vec3& axis_mask = Vec3::Ones()) {
  std::uniform_real_distribution<double> u(-half_range, half_range);
  std::normal_distribution<double> g(0.0, noise_sigma > 0 ? noise_sigma : 1.0);
  const Mat3 R0 = rodrigues(Vec3(1, 2, 3), 2.0);
  std::vector<ToolPose> poses;
  for (int k = 0; k < n; ++k) {
    const Vec3 w(u(rng), u(rng), u(rng));
    ToolPose P;
    P.R = expSO3(w.cwiseProduct(axis_mask)) * R0;
    P.p = kPost - P.R * kTip;
    if (noise_sigma > 0) P.p += Vec3(g(rng), g(rng), g(rng));
    poses.push_back(P);
  }
  return poses;
}

// Independent solution: dense SVD of the stacked 3N x 6 system [R_k -I][tip; post] = -p_k.
Eigen::Matrix<double, 6, 1> denseSvdSolve(const std::vector<ToolPose>& poses, const std::vector<bool>& used,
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
    c.segment<3>(row) = -poses[k].p;
    row += 3;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  if (cond) *cond = svd.singularValues()(0) / svd.singularValues()(5);
  return svd.solve(c);
}

std::vector<ToolPose> readIgstk(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  std::vector<ToolPose> poses;
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    for (char& ch : line)
      if (ch == ',') ch = ' ';
    std::istringstream s(line);
    double tx, ty, tz, qx, qy, qz, qw;
    s >> tx >> ty >> tz >> qx >> qy >> qz >> qw;
    ToolPose P;
    Quat q = quaternionFromXyzw(qx, qy, qz, qw);
    q.normalize();  // 6-digit quaternions
    P.R = q.toRotationMatrix();
    P.p = 1e-3 * Vec3(tx, ty, tz);
    poses.push_back(P);
  }
  return poses;
}

std::vector<ToolPose> readMatrices(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  std::vector<ToolPose> poses;
  Eigen::Matrix4d M;
  while (true) {
    for (int i = 0; i < 16; ++i)
      if (!(f >> M(i / 4, i % 4))) return poses;
    ToolPose P;
    P.R = M.topLeftCorner<3, 3>();
    P.p = 1e-3 * M.topRightCorner<3, 1>();
    poses.push_back(P);
  }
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
    const Vec3 res = poses[k].R * r.tip_offset + poses[k].p - r.pivot_point;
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
    for (ToolPose& P : poses) P.p += Vec3(g(rng), g(rng), g(rng));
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
  poses[3].p += Vec3(0.02, 0, 0);
  poses[17].p += Vec3(0, -0.01, 0.005);
  poses[40].p += Vec3(0.004, 0.004, 0);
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
  poses[5].p.x() = std::nan("");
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
