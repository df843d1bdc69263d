// Tests of calibrateHandEye (hand_eye.h): exact data, Monte Carlo agreement of the predicted covariance of X and Y
// with the empirical one (three noise models), coverage over seeds, outliers, degenerate sets, bad input, and the
// SciKit-Surgery recording against its published calibration.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Cholesky>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/hand_eye.h"
#include "surgnav/core/rotation.h"

namespace surgnav {
namespace {

constexpr double kDeg = M_PI / 180.0;
using Vec12 = Eigen::Matrix<double, 12, 1>;

// T [Exp(alpha), eps]: the core's right perturbation with eta = [alpha; eps] (uncertain_transform.h).
RigidPose perturbRight(const RigidPose& T, const Vec6& eta) {
  return RigidPose{T.R * expSO3(eta.head<3>()), T.t + T.R * eta.tail<3>()};
}

Mat3 randomRotation(std::mt19937& g, double max_angle_per_axis) {
  std::uniform_real_distribution<double> u(-max_angle_per_axis, max_angle_per_axis);
  return expSO3(Vec3(u(g), u(g), u(g)));
}

// A robot holding a marker about 10 cm from its flange, a tracker 1.5 m from the base, hand poses in a
// workspace 0.4-0.8 m in front of the base turned by up to +-max_angle about each axis (rad).
struct Scene {
  RigidPose X;  // T_hand_target
  RigidPose Y;  // T_base_sensor
  std::vector<RigidPose> A, B;
};

Scene makeScene(std::mt19937& g, int n, double max_angle = 45.0 * kDeg) {
  Scene s;
  s.X = RigidPose{randomRotation(g, M_PI), Vec3(0.03, -0.02, 0.095)};
  s.Y = RigidPose{randomRotation(g, M_PI), Vec3(1.2, -0.4, 0.8)};
  const Mat3 R0 = matrixFromRpy(M_PI, 0.0, 0.3);  // tool pointing down
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < n; ++i) {
    const RigidPose A{R0 * randomRotation(g, max_angle), Vec3(0.6 + 0.2 * u(g), 0.2 * u(g), 0.4 + 0.15 * u(g))};
    s.A.push_back(A);
    s.B.push_back(s.Y.inverse() * A * s.X);
  }
  return s;
}

// Noise of one pose: A_i Exp(L_A z_A) (robot, hand frame) and B_i Exp(L_B z_B) (tracker, target frame), with
// eta = [alpha; eps] and the given lower-triangular factors of their covariances.
struct NoiseModel {
  Mat6 L_A = Mat6::Zero(), L_B = Mat6::Zero();
};

NoiseModel isotropicNoise(double rot_B, double t_B, double rot_A, double t_A) {
  NoiseModel m;
  m.L_B.diagonal() << rot_B, rot_B, rot_B, t_B, t_B, t_B;
  m.L_A.diagonal() << rot_A, rot_A, rot_A, t_A, t_A, t_A;
  return m;
}

HandEyeProblem noisyProblem(const Scene& s, const NoiseModel& m, const Eigen::Ref<const Eigen::VectorXd>& z) {
  HandEyeProblem p;
  for (std::size_t i = 0; i < s.A.size(); ++i) {
    p.hand_poses.push_back(perturbRight(s.A[i], m.L_A * z.segment<6>(12 * i)));
    p.sensor_poses.push_back(perturbRight(s.B[i], m.L_B * z.segment<6>(12 * i + 6)));
  }
  return p;
}

Eigen::VectorXd gaussian(std::mt19937& g, int d) {
  std::normal_distribution<double> n01;
  Eigen::VectorXd z(d);
  for (int k = 0; k < d; ++k) z(k) = n01(g);
  return z;
}

// Standard normal samples (rows) whose sample mean is exactly 0 and sample covariance exactly I (moment
// matching: a variance reduction for Monte Carlo of second moments; the first-order part of every covariance
// below is then exact, and what is left is the solver's own nonlinearity and the covariance model).
Eigen::MatrixXd momentMatchedNormals(std::mt19937& g, int trials, int d) {
  Eigen::MatrixXd Z(trials, d);
  for (int t = 0; t < trials; ++t) Z.row(t) = gaussian(g, d).transpose();
  Z.rowwise() -= Z.colwise().mean();
  const Eigen::MatrixXd S = Z.transpose() * Z / trials;
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  return llt.matrixL().solve(Z.transpose()).transpose();
}

// The error of an estimate in the message convention: truth t* = t + dt, R* = Exp(dtheta) R.
Vec6 messageError(const RigidPose& truth, const UncertainTransform& estimate) {
  Vec6 m;
  m.head<3>() = truth.t - estimate.translation();
  m.tail<3>() = logSO3(truth.R * estimate.rotation().transpose());
  return m;
}

Vec12 jointError(const Scene& s, const HandEyeResult& r) {
  Vec12 e;
  e << messageError(s.X, r.hand_to_target), messageError(s.Y, r.base_to_sensor);
  return e;
}

// Monte Carlo trials per scenario. With moment-matched noise the ratios below come out within about 1 % of 1 at
// this count (the remaining spread is the solver's nonlinearity and the covariance model, not sampling).
constexpr int kTrials = 1000;

struct MonteCarlo {
  Mat12 empirical = Mat12::Zero();       // second moment of the error about the truth
  Mat12 mean_predicted = Mat12::Zero();  // mean of joint_covariance
  int sets_with_outliers = 0, sets_full_model = 0;
};

MonteCarlo runMonteCarlo(const Scene& s, const NoiseModel& m, int trials, std::mt19937& g,
                         HandEyeResidualModel model = HandEyeResidualModel::kAuto) {
  const int d = 12 * static_cast<int>(s.A.size());
  const Eigen::MatrixXd Z = momentMatchedNormals(g, trials, d);
  MonteCarlo mc;
  for (int t = 0; t < trials; ++t) {
    HandEyeProblem p = noisyProblem(s, m, Z.row(t).transpose());
    p.residual_model = model;
    const HandEyeResult r = calibrateHandEye(p);
    const Vec12 e = jointError(s, r);
    mc.empirical += e * e.transpose();
    mc.mean_predicted += r.joint_covariance;
    if (!r.outliers.empty()) ++mc.sets_with_outliers;
    if (r.full_residual_covariance) ++mc.sets_full_model;
  }
  mc.empirical /= trials;
  mc.mean_predicted /= trials;
  return mc;
}

// Prints the diagonal ratios empirical / predicted (X: dt, dtheta in the hand frame; Y: dt, dtheta in the base
// frame) and returns the largest |ratio - 1|.
double reportRatios(const char* name, const MonteCarlo& mc) {
  const Vec12 ratio = mc.empirical.diagonal().cwiseQuotient(mc.mean_predicted.diagonal());
  std::printf("[hand-eye MC %s] empirical / predicted variance, X dt xyz dtheta xyz | Y dt xyz dtheta xyz:\n  ", name);
  for (int k = 0; k < 12; ++k) std::printf("%.3f%s", ratio(k), k == 5 ? " | " : " ");
  std::printf("\n  predicted sd: X %.3f %.3f %.3f mm %.4f %.4f %.4f deg | Y %.3f %.3f %.3f mm %.4f %.4f %.4f deg\n",
              1e3 * std::sqrt(mc.mean_predicted(0, 0)), 1e3 * std::sqrt(mc.mean_predicted(1, 1)),
              1e3 * std::sqrt(mc.mean_predicted(2, 2)), std::sqrt(mc.mean_predicted(3, 3)) / kDeg,
              std::sqrt(mc.mean_predicted(4, 4)) / kDeg, std::sqrt(mc.mean_predicted(5, 5)) / kDeg,
              1e3 * std::sqrt(mc.mean_predicted(6, 6)), 1e3 * std::sqrt(mc.mean_predicted(7, 7)),
              1e3 * std::sqrt(mc.mean_predicted(8, 8)), std::sqrt(mc.mean_predicted(9, 9)) / kDeg,
              std::sqrt(mc.mean_predicted(10, 10)) / kDeg, std::sqrt(mc.mean_predicted(11, 11)) / kDeg);
  std::printf("  sets with a rejected pose: %d, sets with the full residual model: %d\n", mc.sets_with_outliers,
              mc.sets_full_model);
  return (ratio.array() - 1.0).abs().maxCoeff();
}

template <class E>
void expectThrowNaming(const std::function<void()>& f, const std::string& what) {
  try {
    f();
    ADD_FAILURE() << "accepted input that should fail naming '" << what << "'";
  } catch (const E& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(HandEye, ExactDataGivesTheTruthAndZeroCovariance) {
  std::mt19937 g(11);
  const Scene s = makeScene(g, 12);
  HandEyeProblem p;
  p.hand_poses = s.A;
  p.sensor_poses = s.B;
  const HandEyeResult r = calibrateHandEye(p);
  EXPECT_LT(rotationAngleBetween(r.hand_to_target.rotation(), s.X.R), 1e-9);
  EXPECT_LT((r.hand_to_target.translation() - s.X.t).norm(), 1e-9);
  EXPECT_LT(rotationAngleBetween(r.base_to_sensor.rotation(), s.Y.R), 1e-9);
  EXPECT_LT((r.base_to_sensor.translation() - s.Y.t).norm(), 1e-9);
  EXPECT_LT(r.rotation_residual_rms, 1e-9);
  EXPECT_LT(r.translation_residual_rms, 1e-9);
  EXPECT_TRUE(r.outliers.empty());
  EXPECT_LT(r.joint_covariance.cwiseAbs().maxCoeff(), 1e-18);
  ASSERT_EQ(r.rotation_residuals.size(), 12u);
  EXPECT_GT(r.rotation_spread, 15.0 * kDeg);  // a +-45 deg fan
  EXPECT_GT(r.condition, 1.0);
  EXPECT_GT(r.iterations, 0);
}

TEST(HandEye, MonteCarloCovarianceTrackerAndRobotNoise) {
  // Tracker 1 mrad / 0.3 mm, robot 0.2 mrad / 0.1 mm: with the default weight (0.1 m/rad) the translation
  // residuals dominate the cost. The robot's rotation error reaches the target through the 10 cm lever of X.
  std::mt19937 g(2024);
  const Scene s = makeScene(g, 15);
  const MonteCarlo mc = runMonteCarlo(s, isotropicNoise(1e-3, 0.3e-3, 2e-4, 0.1e-3), kTrials, g);
  EXPECT_LT(reportRatios("tracker + robot noise, N = 15", mc), 0.05);
  EXPECT_LE(mc.sets_with_outliers, kTrials / 100) << "clean sets should rarely lose a pose to the outlier gate";
}

TEST(HandEye, MonteCarloCovarianceRotationNoiseDominant) {
  // Tracker 3 mrad / 0.05 mm: the default weight 0.1 m/rad is 6x the efficient sigma_t / sigma_r = 0.017 m/rad,
  // so the rotation residuals dominate the cost; the sandwich must not depend on the weight being right.
  std::mt19937 g(77);
  const Scene s = makeScene(g, 15);
  const MonteCarlo mc = runMonteCarlo(s, isotropicNoise(3e-3, 0.05e-3, 1e-4, 0.02e-3), kTrials, g);
  EXPECT_LT(reportRatios("rotation noise dominant, N = 15", mc), 0.05);
  EXPECT_LE(mc.sets_with_outliers, kTrials / 100);
}

TEST(HandEye, MonteCarloCovarianceIsotropicModelBelowTenPoses) {
  // Eight poses: the two-component residual model (the full one needs 10).
  std::mt19937 g(31);
  const Scene s = makeScene(g, 8);
  const MonteCarlo mc = runMonteCarlo(s, isotropicNoise(1e-3, 0.25e-3, 0.0, 0.0), kTrials, g);
  EXPECT_LT(reportRatios("isotropic model, N = 8", mc), 0.05);
  EXPECT_EQ(mc.sets_full_model, 0);
}

TEST(HandEye, MonteCarloCovarianceCorrelatedNoiseUsesTheFullModel) {
  // A camera-like tracker: depth error 0.8 mm, lateral 0.15 mm, and lateral errors coupled to the tilt through a
  // 0.3 m working distance (eps_x = 0.3 alpha_y, eps_y = -0.3 alpha_x). The isotropic model misstates this; the
  // isotropy test must switch to the full 6x6 model and its covariance must match.
  std::mt19937 g(5);
  const Scene s = makeScene(g, 20);
  NoiseModel m;
  Mat3 La = Mat3::Zero();
  La.diagonal() << 1.5e-3, 1.5e-3, 0.3e-3;
  Mat3 D = Mat3::Zero();
  D(0, 1) = 0.3;
  D(1, 0) = -0.3;
  m.L_B.topLeftCorner<3, 3>() = La;
  m.L_B.bottomLeftCorner<3, 3>() = D * La;
  m.L_B.bottomRightCorner<3, 3>().diagonal() << 0.15e-3, 0.15e-3, 0.8e-3;
  m.L_A.diagonal() << 1e-4, 1e-4, 1e-4, 0.05e-3, 0.05e-3, 0.05e-3;
  const MonteCarlo full = runMonteCarlo(s, m, kTrials, g);
  EXPECT_LT(reportRatios("correlated camera-like noise, auto model, N = 20", full), 0.05);
  EXPECT_GE(full.sets_full_model, kTrials * 95 / 100);
  // The same sets with the isotropic model forced: this scenario does need the full model.
  std::mt19937 g2(5);
  const Scene s2 = makeScene(g2, 20);
  const MonteCarlo iso = runMonteCarlo(s2, m, 300, g2, HandEyeResidualModel::kIsotropic);
  const Mat12 ratio_iso = full.empirical.cwiseQuotient(iso.mean_predicted);
  std::printf("  isotropic model forced (mean prediction over 300 sets): largest |empirical / predicted - 1| = %.3f\n",
              (ratio_iso.diagonal().array() - 1.0).abs().maxCoeff());
  EXPECT_GT((ratio_iso.diagonal().array() - 1.0).abs().maxCoeff(), 0.15);
}

// Fraction of data sets (new geometry and noise per seed) whose truth lies inside the 95 % chi2(6) region of X,
// and of Y, built on the reported covariance.
std::pair<double, double> coverage(int sets, int poses, std::uint32_t seed) {
  std::mt19937 g(seed);
  const double limit = chi2inv(0.95, 6);
  int in_x = 0, in_y = 0;
  for (int k = 0; k < sets; ++k) {
    const Scene s = makeScene(g, poses);
    const HandEyeResult r = calibrateHandEye(noisyProblem(s, isotropicNoise(1e-3, 0.3e-3, 2e-4, 0.1e-3),
                                                          gaussian(g, 12 * poses)));
    const Vec12 e = jointError(s, r);
    const Vec6 ex = e.head<6>(), ey = e.tail<6>();
    if (ex.dot(r.hand_to_target.messageCovariance().ldlt().solve(ex)) <= limit) ++in_x;
    if (ey.dot(r.base_to_sensor.messageCovariance().ldlt().solve(ey)) <= limit) ++in_y;
  }
  return {static_cast<double>(in_x) / sets, static_cast<double>(in_y) / sets};
}

TEST(HandEye, ConfidenceRegionsCoverTheTruthOverSeeds) {
  // 1000 sets: the binomial sd of a 95 % coverage is 0.7 %. The covariance estimated from the residuals costs
  // about one point of coverage at 30 poses and three to four at 10 (see the header); a covariance 15 % too small
  // would cost another three.
  const auto [x30, y30] = coverage(1000, 30, 99);
  const auto [x10, y10] = coverage(1000, 10, 98);
  std::printf("[hand-eye coverage] 95 %% chi2(6) regions: N = 30: X %.3f Y %.3f; N = 10: X %.3f Y %.3f\n", x30, y30,
              x10, y10);
  EXPECT_GT(x30, 0.92);
  EXPECT_LT(x30, 0.97);
  EXPECT_GT(y30, 0.92);
  EXPECT_LT(y30, 0.97);
  EXPECT_GT(x10, 0.88);
  EXPECT_LT(x10, 0.97);
  EXPECT_GT(y10, 0.88);
  EXPECT_LT(y10, 0.97);
}

TEST(HandEye, PredictedPrecisionFallsAsOneOverRootNAndWithTheRotationSpread) {
  // doc/robot.md's table: the predicted standard deviations of X and Y (RMS over the three axes, the mean over 20
  // seeded sets) as a function of the number of poses and of the hand rotations' range, with the tracker at
  // 1 mrad / 0.3 mm and the robot at 0.2 mrad / 0.1 mm per pose.
  const int poses[] = {6, 10, 20, 40};
  const double ranges[] = {10.0, 20.0, 30.0, 45.0};  // deg, +- about each axis
  double sd_xt[4][4], sd_yt[4][4];
  std::printf("[hand-eye precision] poses x range: predicted RMS sd of X (mm, deg) | Y (mm, deg), spread (deg)\n");
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      std::mt19937 g(500 + 10 * i + j);
      double xt = 0.0, xr = 0.0, yt = 0.0, yr = 0.0, spread = 0.0;
      const int sets = 20;
      for (int k = 0; k < sets; ++k) {
        const Scene sc = makeScene(g, poses[i], ranges[j] * kDeg);
        HandEyeProblem p = noisyProblem(sc, isotropicNoise(1e-3, 0.3e-3, 2e-4, 0.1e-3), gaussian(g, 12 * poses[i]));
        p.min_rotation_spread = 1.0 * kDeg;  // the table goes below the default gate
        p.reject_outliers = false;           // clean Gaussian sets: the table is about precision
        const HandEyeResult r = calibrateHandEye(p);
        const Mat6 cx = r.hand_to_target.messageCovariance(), cy = r.base_to_sensor.messageCovariance();
        xt += std::sqrt(cx.topLeftCorner<3, 3>().trace() / 3.0);
        xr += std::sqrt(cx.bottomRightCorner<3, 3>().trace() / 3.0);
        yt += std::sqrt(cy.topLeftCorner<3, 3>().trace() / 3.0);
        yr += std::sqrt(cy.bottomRightCorner<3, 3>().trace() / 3.0);
        spread += r.rotation_spread;
      }
      sd_xt[i][j] = 1e3 * xt / sets;
      sd_yt[i][j] = 1e3 * yt / sets;
      std::printf("  N %2d, +-%2.0f deg: X %.3f mm %.4f deg | Y %.3f mm %.4f deg, spread %.1f deg\n", poses[i], ranges[j],
                  sd_xt[i][j], xr / sets / kDeg, sd_yt[i][j], yr / sets / kDeg, spread / sets / kDeg);
    }
  }
  for (int j = 0; j < 4; ++j) {
    // Four times the poses: half the standard deviation (within the scatter of 20 sets).
    EXPECT_NEAR(sd_xt[3][j] / sd_xt[1][j], 0.5, 0.1) << ranges[j];
    EXPECT_NEAR(sd_yt[3][j] / sd_yt[1][j], 0.5, 0.1) << ranges[j];
  }
  for (int i = 0; i < 4; ++i) {
    // A narrow fan leaves X's translation poorly determined: its lever arm is what separates X from Y.
    EXPECT_GT(sd_xt[i][0], 2.0 * sd_xt[i][3]) << poses[i];
    for (int j = 0; j + 1 < 4; ++j) EXPECT_GT(sd_xt[i][j], sd_xt[i][j + 1]) << poses[i] << " " << ranges[j];
  }
}

// A realistic noisy set (tracker 1 mrad / 0.3 mm, robot 0.2 mrad / 0.1 mm).
HandEyeProblem noisy(const Scene& s, std::mt19937& g) {
  return noisyProblem(s, isotropicNoise(1e-3, 0.3e-3, 2e-4, 0.1e-3), gaussian(g, 12 * static_cast<int>(s.A.size())));
}

// Corrupts the tracker reading of pose i by a rotation of `deg` and a shift of `mm` in random directions.
void corrupt(HandEyeProblem& p, std::size_t i, double deg, double mm, std::mt19937& g) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Vec3 axis = Vec3(u(g), u(g), u(g)).normalized(), dir = Vec3(u(g), u(g), u(g)).normalized();
  p.sensor_poses[i] = p.sensor_poses[i] * RigidPose{expSO3(deg * kDeg * axis), 1e-3 * mm * dir};
}

HandEyeProblem corrupted(const Scene& s, std::mt19937& g, const std::vector<std::size_t>& bad, double deg,
                         double mm) {
  HandEyeProblem p = noisy(s, g);
  for (std::size_t i : bad) corrupt(p, i, deg, mm, g);
  return p;
}

TEST(HandEye, OutliersAreFlaggedAndTheFitIsClean) {
  std::mt19937 g(404);
  const Scene s = makeScene(g, 20);
  HandEyeProblem p = noisy(s, g);
  corrupt(p, 4, 3.0, 0.0, g);   // a 3 deg rotation outlier
  corrupt(p, 13, 0.0, 8.0, g);  // an 8 mm translation outlier
  const HandEyeResult r = calibrateHandEye(p);
  EXPECT_EQ(r.outliers, (std::vector<std::size_t>{4, 13}));
  EXPECT_GT(r.rotation_residuals[4], 2.0 * kDeg);
  EXPECT_GT(r.translation_residuals[13], 5e-3);
  // What is left is the clean fit: the truth inside its 99.9 % regions.
  const Vec12 e = jointError(s, r);
  const Vec6 ex = e.head<6>(), ey = e.tail<6>();
  EXPECT_LT(ex.dot(r.hand_to_target.messageCovariance().ldlt().solve(ex)), chi2inv(0.999, 6));
  EXPECT_LT(ey.dot(r.base_to_sensor.messageCovariance().ldlt().solve(ey)), chi2inv(0.999, 6));
  EXPECT_LT(r.translation_residual_rms, 1e-3);

  // Without the gate the two poses stay in and the residuals show it.
  p.reject_outliers = false;
  const HandEyeResult raw = calibrateHandEye(p);
  EXPECT_TRUE(raw.outliers.empty());
  EXPECT_GT(raw.rotation_residual_rms, 2.0 * r.rotation_residual_rms);
}

TEST(HandEye, FiveOutliersOfEighteenAreFoundSevenAreRefused) {
  std::mt19937 g(808);
  const Scene s = makeScene(g, 18);
  const std::vector<std::size_t> five{1, 5, 9, 12, 16};
  const HandEyeResult r = calibrateHandEye(corrupted(s, g, five, 4.0, 10.0));
  EXPECT_EQ(r.outliers, five);
  // Seven of 18 is more than a third.
  expectThrowNaming<DegenerateInputError>(
      [&] { calibrateHandEye(corrupted(s, g, {0, 2, 5, 8, 11, 14, 17}, 4.0, 10.0)); }, "more than a third");
}

TEST(HandEye, RefusesRotationsAboutOneAxis) {
  std::mt19937 g(3);
  Scene s = makeScene(g, 12);
  std::uniform_real_distribution<double> u(-60.0 * kDeg, 60.0 * kDeg);
  for (std::size_t i = 0; i < s.A.size(); ++i) {
    s.A[i].R = matrixFromRpy(M_PI, 0.0, 0.0) * rodrigues(Vec3(0.2, -0.3, 1.0), u(g));
    s.B[i] = s.Y.inverse() * s.A[i] * s.X;
  }
  HandEyeProblem p = noisyProblem(s, isotropicNoise(1e-3, 0.3e-3, 0.0, 0.0), gaussian(g, 12 * 12));
  expectThrowNaming<DegenerateInputError>([&] { calibrateHandEye(p); }, "rotation spread");
  expectThrowNaming<DegenerateInputError>([&] { calibrateHandEye(p); }, "below the minimum 5 deg");
  // The gate is what refuses it: without it the normal matrix is nearly singular.
  p.min_rotation_spread = 0.0;
  expectThrowNaming<DegenerateInputError>([&] { calibrateHandEye(p); }, "condition");
}

TEST(HandEye, RefusesTwoPosesAndTinyRotations) {
  std::mt19937 g(4);
  const Scene two = makeScene(g, 2);
  HandEyeProblem p;
  p.hand_poses = two.A;
  p.sensor_poses = two.B;
  expectThrowNaming<DegenerateInputError>([&] { calibrateHandEye(p); }, "2 poses, at least 6");
  const Scene tiny = makeScene(g, 15, 1.0 * kDeg);
  p.hand_poses = tiny.A;
  p.sensor_poses = tiny.B;
  expectThrowNaming<DegenerateInputError>([&] { calibrateHandEye(p); }, "rotation spread");
}

TEST(HandEye, RefusesAboveTheConditionLimitAndTooFewPosesAfterRejection) {
  std::mt19937 g(6);
  const Scene s = makeScene(g, 10);
  HandEyeProblem p = noisy(s, g);
  p.max_condition = 1.5;
  expectThrowNaming<DegenerateInputError>([&] { calibrateHandEye(p); }, "condition");
  // Six poses, one an outlier: five left, below min_poses.
  const Scene six = makeScene(g, 6);
  expectThrowNaming<DegenerateInputError>([&] { calibrateHandEye(corrupted(six, g, {2}, 5.0, 20.0)); },
                                          "poses left after outlier rejection");
}

TEST(HandEye, BadInputNamesTheFieldAndIndex) {
  std::mt19937 g(8);
  const Scene s = makeScene(g, 8);
  HandEyeProblem good;
  good.hand_poses = s.A;
  good.sensor_poses = s.B;
  auto with = [&](const std::function<void(HandEyeProblem&)>& change) {
    HandEyeProblem p = good;
    change(p);
    return [p] { calibrateHandEye(p); };
  };
  expectThrowNaming<InvalidInputError>(with([](HandEyeProblem& p) { p.hand_poses[3].t.y() = NAN; }),
                                       "hand_poses[3]");
  expectThrowNaming<InvalidInputError>(with([](HandEyeProblem& p) { p.sensor_poses[2].R *= 1.05; }),
                                       "sensor_poses[2].R is not a rotation");
  expectThrowNaming<InvalidInputError>(
      with([](HandEyeProblem& p) { p.hand_poses[5].R.col(2) *= -1.0; }), "hand_poses[5].R");  // a reflection
  expectThrowNaming<InvalidInputError>(with([](HandEyeProblem& p) { p.sensor_poses.pop_back(); }),
                                       "sensor_poses 7");
  expectThrowNaming<InvalidInputError>(with([](HandEyeProblem& p) { p.rotation_weight = 0.0; }), "rotation_weight");
  expectThrowNaming<InvalidInputError>(with([](HandEyeProblem& p) { p.outlier_sigmas = NAN; }), "outlier_sigmas");
  expectThrowNaming<InvalidInputError>(with([](HandEyeProblem& p) { p.isotropy_confidence = 1.0; }),
                                       "isotropy_confidence");
  expectThrowNaming<InvalidInputError>(with([](HandEyeProblem& p) { p.min_poses = 2; }), "min_poses");
  // A measured rotation a little off orthonormal (real trackers: ~1e-4) is projected, not refused.
  HandEyeProblem off = good;
  off.sensor_poses[1].R(0, 1) += 2e-4;
  const HandEyeResult r = calibrateHandEye(off);
  EXPECT_LT(rotationAngleBetween(r.hand_to_target.rotation(), s.X.R), 1e-3);
}

// ---- Real data: SciKit-Surgery hand-eye recording (read /work/shared/data/real/README.md) ----

bool loadMatrixMm(const std::string& path, RigidPose& T) {
  std::ifstream in(path);
  if (!in) return false;
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) in >> M(r, c);  // CRLF: '\r' is whitespace to operator>>
  if (!in) return false;
  T.R = orthonormalizeSvd(M.topLeftCorner<3, 3>());
  T.t = 1e-3 * M.topRightCorner<3, 1>();  // mm -> m
  return true;
}

// The cost of hand_eye.h, written out here: sum w^2 |log R_E|^2 + |t_E|^2, E_i = (A_i X)^-1 (Y B_i).
double weightedCost(const HandEyeProblem& p, const RigidPose& X, const RigidPose& Y) {
  double c = 0.0;
  for (std::size_t i = 0; i < p.hand_poses.size(); ++i) {
    const RigidPose E = (p.hand_poses[i] * X).inverse() * (Y * p.sensor_poses[i]);
    c += p.rotation_weight * p.rotation_weight * logSO3(E.R).squaredNorm() + E.t.squaredNorm();
  }
  return c;
}

// Quasi-Newton (BFGS) with central-difference gradients and a backtracking Armijo line search: a method of its
// own (no analytic Jacobian, no Gauss-Newton model), to find the best achievable cost independently.
Vec12 bfgsNumeric(const std::function<double(const Vec12&)>& f, Vec12 x, const Vec12& scale) {
  const auto gradient = [&](const Vec12& q) {
    Vec12 g;
    for (int k = 0; k < 12; ++k) {
      const double h = 1e-6 * scale(k);
      Vec12 a = q, b = q;
      a(k) += h;
      b(k) -= h;
      g(k) = (f(a) - f(b)) / (2.0 * h);
    }
    return g;
  };
  Mat12 H = scale.cwiseAbs2().asDiagonal();  // inverse Hessian estimate
  double fx = f(x);
  Vec12 g = gradient(x);
  for (int it = 0; it < 1000; ++it) {
    const Vec12 d = -H * g;
    const double slope = g.dot(d);
    if (!(slope < 0.0)) {
      H = scale.cwiseAbs2().asDiagonal();  // lost descent: restart from the scaled steepest descent
      continue;
    }
    double alpha = 1.0, f1 = f(x + d);
    int halvings = 0;
    while (f1 > fx + 1e-4 * alpha * slope && halvings < 60) {
      alpha *= 0.5;
      f1 = f(x + alpha * d);
      ++halvings;
    }
    if (halvings == 60) break;  // no decrease left at rounding level
    const Vec12 step = alpha * d;
    x += step;
    const Vec12 g1 = gradient(x);
    const Vec12 y = g1 - g;
    const double sy = step.dot(y);
    if (sy > 0.0) {
      const double rho = 1.0 / sy;
      const Mat12 V = Mat12::Identity() - rho * y * step.transpose();
      H = V.transpose() * H * V + rho * step * step.transpose();
    }
    const double gain = fx - f1;
    fx = f1;
    g = g1;
    if (gain <= 1e-15 * fx) break;
  }
  return x;
}

TEST(HandEye, SciKitSurgeryRecordingAgainstPublishedCalibration) {
  const std::string dir = std::string(SURGNAV_SHARED_DATA_DIR) + "/sksurgery_handeye/18_36_09/";
  // Mapping onto A_i X = Y B_i (base = plate marker pm, hand = scope marker sm, sensor = the plate's pattern
  // model, target = the left camera):
  //   A_i = T_pm_sm = inv(calib_obj_tracking_i) * device_tracking_i,  B_i = T_model_cam = inv(extrinsics_i),
  //   X = T_sm_cam = inv(handeye) (handeye is camera_T_marker),       Y = T_pm_model = pattern2marker.
  HandEyeProblem p;
  for (int i = 0; i < 10; ++i) {
    RigidPose device, plate, extrinsics;
    const std::string n = std::to_string(i) + ".txt";
    if (!loadMatrixMm(dir + "calib.device_tracking." + n, device) ||
        !loadMatrixMm(dir + "calib.calib_obj_tracking." + n, plate) ||
        !loadMatrixMm(dir + "calib.left.extrinsics." + n, extrinsics)) {
      FAIL() << "missing or unreadable real data for frame " << i << " in " << dir;
    }
    p.hand_poses.push_back(plate.inverse() * device);
    p.sensor_poses.push_back(extrinsics.inverse());
  }
  RigidPose handeye, pattern2marker;
  if (!loadMatrixMm(dir + "calib.left.handeye.txt", handeye) ||
      !loadMatrixMm(dir + "calib.left.pattern2marker.txt", pattern2marker)) {
    FAIL() << "missing or unreadable published calibration in " << dir;
  }
  const RigidPose X_pub = handeye.inverse(), Y_pub = pattern2marker;

  const HandEyeResult r = calibrateHandEye(p);  // rotation_weight 0.1 m/rad = 100 mm per radian
  const RigidPose X{r.hand_to_target.rotation(), r.hand_to_target.translation()};
  const RigidPose Y{r.base_to_sensor.rotation(), r.base_to_sensor.translation()};
  const double dx_deg = rotationAngleBetween(X.R, X_pub.R) / kDeg, dx_mm = 1e3 * (X.t - X_pub.t).norm();
  const double dy_deg = rotationAngleBetween(Y.R, Y_pub.R) / kDeg, dy_mm = 1e3 * (Y.t - Y_pub.t).norm();
  double pub_rot = 0.0, pub_tra = 0.0;
  for (std::size_t i = 0; i < 10; ++i) {
    const RigidPose E = (p.hand_poses[i] * X_pub).inverse() * (Y_pub * p.sensor_poses[i]);
    pub_rot += logSO3(E.R).squaredNorm();
    pub_tra += E.t.squaredNorm();
  }
  pub_rot = std::sqrt(pub_rot / 10.0);
  pub_tra = std::sqrt(pub_tra / 10.0);

  // The best achievable weighted cost, found independently: numeric-gradient BFGS over 12 parameters
  // (X = X0 [Exp(a), t0 + b], Y likewise) from the published pair and from 7 starts up to 10 deg / 20 mm from it.
  const auto cost = [&](const RigidPose& X0, const RigidPose& Y0, const Vec12& q) {
    return weightedCost(p, RigidPose{X0.R * expSO3(q.segment<3>(0)), X0.t + q.segment<3>(3)},
                        RigidPose{Y0.R * expSO3(q.segment<3>(6)), Y0.t + q.segment<3>(9)});
  };
  std::mt19937 g(2022);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vec12 scale;  // rad, m
  scale << Vec3::Constant(0.01), Vec3::Constant(0.002), Vec3::Constant(0.01), Vec3::Constant(0.002);
  double best = std::numeric_limits<double>::infinity();
  for (int start = 0; start < 8; ++start) {
    RigidPose X0 = X_pub, Y0 = Y_pub;
    if (start > 0) {
      X0 = RigidPose{X_pub.R * expSO3(10.0 * kDeg * Vec3(u(g), u(g), u(g)) / std::sqrt(3.0)),
                     X_pub.t + 0.02 * Vec3(u(g), u(g), u(g)) / std::sqrt(3.0)};
      Y0 = RigidPose{Y_pub.R * expSO3(10.0 * kDeg * Vec3(u(g), u(g), u(g)) / std::sqrt(3.0)),
                     Y_pub.t + 0.02 * Vec3(u(g), u(g), u(g)) / std::sqrt(3.0)};
    }
    const auto f = [&](const Vec12& q) { return cost(X0, Y0, q); };
    best = std::min(best, f(bfgsNumeric(f, Vec12::Zero(), scale)));
  }
  const double solver_rms = std::sqrt(weightedCost(p, X, Y) / 10.0), best_rms = std::sqrt(best / 10.0);
  const double pub_rms = std::sqrt(weightedCost(p, X_pub, Y_pub) / 10.0);

  std::printf("[hand-eye SciKit-Surgery 18_36_09] X = T_sm_cam vs inv(handeye): %.3f deg %.2f mm; "
              "Y = T_pm_model vs pattern2marker: %.3f deg %.2f mm\n", dx_deg, dx_mm, dy_deg, dy_mm);
  std::printf("  pose residual RMS: %.3f deg %.3f mm (published pair: %.3f deg %.3f mm); weighted RMS at 100 mm/rad:"
              " solver %.6f mm, BFGS best of 8 starts %.6f mm, published %.4f mm\n",
              r.rotation_residual_rms / kDeg, 1e3 * r.translation_residual_rms, pub_rot / kDeg, 1e3 * pub_tra,
              1e3 * solver_rms, 1e3 * best_rms, 1e3 * pub_rms);
  std::printf("  rotation spread %.2f deg, condition %.2f, outliers %zu, full residual model %d (statistic %.1f, "
              "limit %.1f); sd X %.2f %.2f %.2f mm %.3f %.3f %.3f deg\n",
              r.rotation_spread / kDeg, r.condition, r.outliers.size(), r.full_residual_covariance ? 1 : 0,
              r.isotropy_statistic, r.isotropy_limit, 1e3 * std::sqrt(r.joint_covariance(0, 0)),
              1e3 * std::sqrt(r.joint_covariance(1, 1)), 1e3 * std::sqrt(r.joint_covariance(2, 2)),
              std::sqrt(r.joint_covariance(3, 3)) / kDeg, std::sqrt(r.joint_covariance(4, 4)) / kDeg,
              std::sqrt(r.joint_covariance(5, 5)) / kDeg);

  // (a) the weighted residual is within 5 % of the best achievable at that weight;
  EXPECT_LE(solver_rms, 1.05 * best_rms);
  EXPECT_LT(solver_rms, pub_rms);
  // (b) X and Y within 1 deg / 5 mm of the published calibration.
  EXPECT_LT(dx_deg, 1.0);
  EXPECT_LT(dx_mm, 5.0);
  EXPECT_LT(dy_deg, 1.0);
  EXPECT_LT(dy_mm, 5.0);
  EXPECT_TRUE(r.outliers.empty());
}

}  // namespace
}  // namespace surgnav
