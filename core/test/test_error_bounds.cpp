// Error bounds: the chi-square quantile, rms / bound / worst case on analytic covariances, bad confidence.
#include <gtest/gtest.h>

#include <random>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

TEST(ErrorBounds, ChiSquareQuantileWithThreeDegreesOfFreedom) {
  EXPECT_NEAR(chi2inv3(0.95), 7.814728, 1e-6);   // doc/conventions.md section 4
  EXPECT_NEAR(chi2inv3(0.99), 11.344867, 1e-6);  // standard tables
  EXPECT_NEAR(chi2inv3(0.5), 2.365974, 1e-6);
  EXPECT_NEAR(chi2inv3(0.9973), 14.156, 2e-3);
  for (double c : {1e-6, 0.01, 0.3, 0.6827, 0.9, 0.999, 1 - 1e-9}) EXPECT_NEAR(chi2cdf3(chi2inv3(c)), c, 1e-12);
}

TEST(ErrorBounds, ConfidenceOutsideTheOpenUnitIntervalIsRefused) {
  for (double c : {0.0, 1.0, -0.5, 1.5, std::nan("")}) {
    try {
      chi2inv3(c);
      ADD_FAILURE() << "confidence " << c << " accepted";
    } catch (const InvalidInputError& e) {
      EXPECT_NE(std::string(e.what()).find("confidence"), std::string::npos);
    }
  }
}

TEST(ErrorBounds, FiguresOfADiagonalCovariance) {
  const Mat3 S = Vec3(1e-6, 4e-6, 9e-6).asDiagonal();  // sigmas 1, 2, 3 mm
  EXPECT_NEAR(rmsError(S), std::sqrt(14e-6), 1e-15);
  EXPECT_NEAR(confidenceBound(S, 0.95), std::sqrt(7.814728 * 9e-6), 1e-8);
  const ErrorFigures f = errorFigures(S, Vec3(3e-3, 4e-3, 0), 0.95);
  EXPECT_NEAR(f.worst_case, 5e-3, 1e-15);
}

TEST(ErrorBounds, TheBoundUsesTheLargestEigenvalueOfAnyCovariance) {
  // Against Eigen's iterative solver (an independent computation), on seeded random covariances with correlations,
  // nearly equal and widely spread eigenvalues: bound = sqrt(chi2inv(c, 3) lambda_max), never the trace's share.
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 500; ++k) {
    Mat3 A;
    for (int i = 0; i < 9; ++i) A(i / 3, i % 3) = u(rng);
    const Eigen::HouseholderQR<Mat3> qr(A);
    const Mat3 Q = qr.householderQ();
    const Vec3 lambda = Vec3(std::pow(10.0, 3 * u(rng)), std::pow(10.0, 3 * u(rng)), std::pow(10.0, 3 * u(rng))) *
                        (k % 5 == 0 ? 0.0 : 1e-6);
    Mat3 S = Q * (k % 7 == 0 ? Vec3(2e-6, 2e-6 * (1 + 1e-9), 1e-6) : lambda).asDiagonal() * Q.transpose();
    S = (0.5 * (S + S.transpose())).eval();
    Eigen::SelfAdjointEigenSolver<Mat3> eig(S, Eigen::EigenvaluesOnly);
    const double want = eig.eigenvalues().maxCoeff();
    EXPECT_NEAR(largestSymmetricEigenvalue(S), want, 1e-12 * std::max(S.norm(), 1e-30)) << S;
    EXPECT_NEAR(confidenceBound(S, 0.95), std::sqrt(chi2inv3(0.95) * std::max(want, 0.0)),
                1e-9 * std::sqrt(std::max(S.norm(), 1e-30)));
  }
}

TEST(ErrorBounds, TipReportOfAnEdgeWithOnlyRotationErrorIsTheLeverArm) {
  // sigma = 1 mrad about the parent z only; a tip 0.2 m along the child x of an identity edge moves along y.
  Mat6 cov = Mat6::Zero();
  cov(5, 5) = 1e-6;
  Vec6 b = Vec6::Zero();
  b[5] = 2e-3;  // 2 mrad worst case
  const UncertainTransform T = UncertainTransform::fromMessage(Mat3::Identity(), Vec3::Zero(), cov, b);
  const PointErrorReport r = pointErrorReport(T, Vec3(0.2, 0, 0));
  EXPECT_NEAR(r.point.covariance(1, 1), 0.04 * 1e-6, 1e-18);
  EXPECT_NEAR(r.position.rms, 0.2e-3, 1e-12);
  EXPECT_NEAR(r.position.worst_case, 0.4e-3, 1e-12);
  EXPECT_NEAR(r.orientation.rms, 1e-3, 1e-12);
  EXPECT_NEAR(r.orientation.worst_case, 2e-3, 1e-12);
  EXPECT_NEAR(r.orientation.bound, std::sqrt(7.814728) * 1e-3, 1e-9);
  EXPECT_THROW(pointErrorReport(T, Vec3(std::nan(""), 0, 0)), InvalidInputError);
}
