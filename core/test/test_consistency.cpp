// Consistency and verification (doc/conventions.md section 8; the chi-square quantiles: test_chi_square.cpp): the
// discrepancy test of two estimates of one transform (analytic cases and Monte Carlo: d2 ~ chi2(6), detection of
// a bump), first-order fusion (analytic, exact and singular cases, Monte Carlo with independent and correlated
// estimates) and landmark verification.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "surgnav/core/consistency.h"
#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "expect_invalid.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

using namespace surgnav;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double relativeFrobenius(const Eigen::MatrixXd& estimate, const Eigen::MatrixXd& reference) {
  return (estimate - reference).norm() / reference.norm();
}

// A random SPD covariance over [dt; dtheta] with the given sigmas and correlations between every component.
Mat6 randomCovariance(std::mt19937& rng, double sigma_trans, double sigma_rot) {
  std::normal_distribution<double> n(0.0, 1.0);
  Mat6 L = Mat6::Zero();
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j <= i; ++j) L(i, j) = (i == j) ? 1.0 : 0.4 * n(rng);
  Mat6 C = L * L.transpose();
  const Vec6 d = C.diagonal().cwiseSqrt().cwiseInverse();
  C = d.asDiagonal() * C * d.asDiagonal();
  Vec6 s;
  s << sigma_trans, sigma_trans, sigma_trans, sigma_rot, sigma_rot, sigma_rot;
  return s.asDiagonal() * C * s.asDiagonal();
}

Vec6 diag6(double tx, double ty, double tz, double rx, double ry, double rz) {
  Vec6 v;
  v << tx, ty, tz, rx, ry, rz;
  return v;
}

// A sample of N(0, C) through the Cholesky factor L.
Vec6 draw(std::mt19937& rng, const Mat6& L) {
  std::normal_distribution<double> n01(0.0, 1.0);
  Vec6 u;
  for (int k = 0; k < 6; ++k) u[k] = n01(rng);
  return L * u;
}

// The message-convention perturbation of (R, t): t* = t + dt, R* = Exp(dtheta) R.
struct Pose {
  Mat3 R;
  Vec3 t;
};
Pose perturb(const Pose& p, const Vec6& m) { return {expSO3(m.tail<3>()) * p.R, p.t + m.head<3>()}; }

// The error of an estimate against the truth, message convention: [t - t_true; Log(R R_true^T)].
Vec6 errorOf(const UncertainTransform& T, const Pose& truth) {
  Vec6 e;
  e.head<3>() = T.translation() - truth.t;
  e.tail<3>() = logSO3(orthonormalizeSvd(T.rotation() * truth.R.transpose()));
  return e;
}

const Pose kTruth{rodrigues(Vec3(0.3, -0.5, 0.8), 1.1), Vec3(0.12, -0.34, 0.56)};

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Discrepancy: analytic cases

TEST(Discrepancy, IdenticalEstimatesAgreeExactly) {
  std::mt19937 rng(1);
  const UncertainTransform T = UncertainTransform::fromMessage(kTruth.R, kTruth.t, randomCovariance(rng, 5e-4, 1e-3));
  const TransformDiscrepancy d = transformDiscrepancy(T, T);
  EXPECT_LE(d.z.norm(), 1e-15);
  EXPECT_LE(d.d2, 1e-18);
  EXPECT_TRUE(d.consistent);
  EXPECT_EQ(d.rank, 6);
  EXPECT_NEAR(d.threshold, 12.591587, 1e-6);
  EXPECT_LE((d.covariance - 2.0 * T.messageCovariance()).cwiseAbs().maxCoeff(), 1e-20);
}

TEST(Discrepancy, PureTranslationOffsetWithDiagonalCovariances) {
  // C_live + C_exp translation diagonal = (1+3, 4+1, 1+1) mm^2; offset (2, -1, 0.5) mm:
  // d2 = 4/4 + 1/5 + 0.25/2 = 1.325.
  const Mat6 C_live = diag6(1e-6, 4e-6, 1e-6, 1e-6, 1e-6, 1e-6).asDiagonal();
  const Mat6 C_exp = diag6(3e-6, 1e-6, 1e-6, 4e-6, 4e-6, 4e-6).asDiagonal();
  const UncertainTransform expected = UncertainTransform::fromMessage(kTruth.R, kTruth.t, C_exp);
  const UncertainTransform live =
      UncertainTransform::fromMessage(kTruth.R, kTruth.t + Vec3(2e-3, -1e-3, 0.5e-3), C_live);
  const TransformDiscrepancy d = transformDiscrepancy(live, expected, 0.95);
  EXPECT_NEAR(d.d2, 1.325, 1e-9);
  EXPECT_TRUE(d.consistent);
  EXPECT_NEAR(d.translation_error, std::sqrt(5.25) * 1e-3, 1e-15);
  EXPECT_LE(d.rotation_error, 1e-15);
  EXPECT_LE((d.z.head<3>() - Vec3(2e-3, -1e-3, 0.5e-3)).norm(), 1e-15);
  // 10 mm along x: d2 = 100 / 4 = 25 > 12.59.
  const UncertainTransform far = UncertainTransform::fromMessage(kTruth.R, kTruth.t + Vec3(10e-3, 0, 0), C_live);
  const TransformDiscrepancy d_far = transformDiscrepancy(far, expected, 0.95);
  EXPECT_NEAR(d_far.d2, 25.0, 1e-8);
  EXPECT_FALSE(d_far.consistent);
  // The same figures at 0.99: the threshold moves, d2 does not.
  EXPECT_NEAR(transformDiscrepancy(far, expected, 0.99).threshold, 16.811894, 1e-6);
  expectInvalidNaming([&] { transformDiscrepancy(far, expected, 1.0); }, "confidence");
}

TEST(Discrepancy, RotationOffsetIsExpressedInTheParentFrame) {
  // R_live = Exp(2 mrad about a's z) R_exp with a non-trivial R_exp: z = (0, 0, 0, 0, 0, 2e-3) in frame a
  // (a child-frame difference would be R^T of that). Variances about z: 1e-6 + 1e-6 rad^2, d2 = 4e-6 / 2e-6 = 2.
  const Mat6 C = diag6(1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6).asDiagonal();
  const UncertainTransform expected = UncertainTransform::fromMessage(kTruth.R, kTruth.t, C);
  const UncertainTransform live =
      UncertainTransform::fromMessage(rodrigues(Vec3::UnitZ(), 2e-3) * kTruth.R, kTruth.t, C);
  const TransformDiscrepancy d = transformDiscrepancy(live, expected);
  EXPECT_LE((d.z - diag6(0, 0, 0, 0, 0, 2e-3)).norm(), 1e-15);
  EXPECT_NEAR(d.d2, 2.0, 1e-9);
  EXPECT_NEAR(d.rotation_error, 2e-3, 1e-15);
  EXPECT_LE(d.translation_error, 1e-15);
}

TEST(Discrepancy, ExactEstimatesAreConsistentOnlyWhenEqual) {
  const UncertainTransform exact(kTruth.R, kTruth.t);
  const TransformDiscrepancy same = transformDiscrepancy(exact, UncertainTransform(kTruth.R, kTruth.t));
  EXPECT_EQ(same.d2, 0.0);
  EXPECT_TRUE(same.consistent);
  EXPECT_EQ(same.rank, 0);
  // 1 um apart with zero covariance: impossible under the model, d2 = +inf (not NaN).
  const UncertainTransform moved(kTruth.R, kTruth.t + Vec3(0, 1e-6, 0));
  const TransformDiscrepancy apart = transformDiscrepancy(moved, exact);
  EXPECT_EQ(apart.d2, kInf);
  EXPECT_FALSE(apart.consistent);
  const UncertainTransform turned(rodrigues(Vec3::UnitX(), 1e-6) * kTruth.R, kTruth.t);
  EXPECT_EQ(transformDiscrepancy(turned, exact).d2, kInf);

  // Translation-only error models (rotation exact, rank 3): a translation offset is tested on the translation
  // block alone (d2 = (3 mm)^2 / (2 * 1 mm^2) = 4.5), a rotation offset is impossible.
  const Mat6 C_trans = diag6(1e-6, 1e-6, 1e-6, 0, 0, 0).asDiagonal();
  const UncertainTransform a = UncertainTransform::fromMessage(kTruth.R, kTruth.t, C_trans);
  const UncertainTransform b = UncertainTransform::fromMessage(kTruth.R, kTruth.t + Vec3(0, 0, 3e-3), C_trans);
  const TransformDiscrepancy d_trans = transformDiscrepancy(b, a);
  EXPECT_EQ(d_trans.rank, 3);
  EXPECT_NEAR(d_trans.d2, 4.5, 1e-9);
  EXPECT_TRUE(d_trans.consistent);
  const UncertainTransform c = UncertainTransform::fromMessage(turned.rotation(), kTruth.t, C_trans);
  const TransformDiscrepancy d_rot = transformDiscrepancy(c, a);
  EXPECT_EQ(d_rot.d2, kInf);
  EXPECT_FALSE(d_rot.consistent);
  EXPECT_NEAR(d_rot.rotation_error, 1e-6, 1e-15);
}

TEST(Discrepancy, CrossCovarianceIsSubtractedTwice) {
  // C_live = C_exp = s^2 I, C_xy = rho s^2 I: C = 2 (1 - rho) s^2 I. With rho = 0.5, C = s^2 I.
  const double s2 = 1e-6;
  const Mat6 C = s2 * Mat6::Identity();
  const UncertainTransform expected = UncertainTransform::fromMessage(kTruth.R, kTruth.t, C);
  const UncertainTransform live = UncertainTransform::fromMessage(
      rodrigues(Vec3::UnitY(), 1e-3) * kTruth.R, kTruth.t + Vec3(1e-3, 0, -2e-3), C);
  const double z2 = 1e-6 + 4e-6 + 1e-6;
  const TransformDiscrepancy independent = transformDiscrepancy(live, expected);
  EXPECT_NEAR(independent.d2, z2 / (2 * s2), 1e-8);
  const TransformDiscrepancy correlated = transformDiscrepancy(live, expected, 0.5 * C);
  EXPECT_NEAR(correlated.d2, z2 / s2, 1e-8);
  EXPECT_LE((correlated.covariance - C).cwiseAbs().maxCoeff(), 1e-20);
  // Negative correlation makes the difference noisier: rho = -0.5, C = 3 s^2 I.
  EXPECT_NEAR(transformDiscrepancy(live, expected, -0.5 * C).d2, z2 / (3 * s2), 1e-8);
  // Fully correlated (the same error in both): the difference has no spread, so any difference is impossible.
  EXPECT_EQ(transformDiscrepancy(live, expected, C).d2, kInf);
  EXPECT_EQ(transformDiscrepancy(expected, expected, C).d2, 0.0);
  // A cross-covariance larger than the two estimates allow, or NaN, is refused naming it.
  expectInvalidNaming([&] { transformDiscrepancy(live, expected, 1.5 * C); }, "cross-covariance");
  Mat6 bad = Mat6::Zero();
  bad(2, 4) = std::nan("");
  expectInvalidNaming([&] { transformDiscrepancy(live, expected, bad); }, "cross-covariance");
}

TEST(Discrepancy, SmallestDetectableChangeReachesTheThreshold) {
  const Mat6 C = diag6(4e-6, 1e-6, 9e-6, 1e-6, 4e-6, 1e-6).asDiagonal();
  const double thr = chi2inv(0.95, 6);
  // Along x: s = sqrt(thr * 4e-6); about y: s = sqrt(thr * 4e-6) rad.
  EXPECT_NEAR(smallestDetectableChange(C, diag6(1, 0, 0, 0, 0, 0)), std::sqrt(thr * 4e-6), 1e-15);
  EXPECT_NEAR(smallestDetectableChange(C, diag6(0, 0, 0, 0, -3, 0)), std::sqrt(thr * 4e-6), 1e-15);
  // A mixed direction (normalised inside): d2 of s u equals the threshold.
  const Vec6 u = diag6(1, -2, 0.5, 0, 0.3, 1).normalized();
  const double s = smallestDetectableChange(C, 7.0 * u, 0.99);
  EXPECT_NEAR(mahalanobisSquared(s * u, C), chi2inv(0.99, 6), 1e-9);
  // A change the model says cannot happen (null direction) is detectable at any size.
  Mat6 C_trans = C;
  C_trans.bottomRightCorner<3, 3>().setZero();
  EXPECT_EQ(smallestDetectableChange(C_trans, diag6(0, 0, 0, 1, 0, 0)), 0.0);
  EXPECT_NEAR(smallestDetectableChange(C_trans, diag6(0, 0, 1, 0, 0, 0)), std::sqrt(thr * 9e-6), 1e-15);
  // From a discrepancy result.
  const UncertainTransform T = UncertainTransform::fromMessage(kTruth.R, kTruth.t, 0.5 * C);
  const TransformDiscrepancy d = transformDiscrepancy(T, T);
  EXPECT_NEAR(smallestDetectableChange(d, diag6(1, 0, 0, 0, 0, 0)), std::sqrt(thr * 4e-6), 1e-12);
  expectInvalidNaming([&] { smallestDetectableChange(C, Vec6::Zero()); }, "direction");
  expectInvalidNaming([&] { smallestDetectableChange(C, diag6(std::nan(""), 0, 0, 0, 0, 0)); }, "direction");
  expectInvalidNaming([&] { smallestDetectableChange(-C, diag6(1, 0, 0, 0, 0, 0)); }, "covariance");
}

// ---------------------------------------------------------------------------------------------------------------
// Discrepancy: Monte Carlo

TEST(DiscrepancyMonteCarlo, D2OfTwoIndependentEstimatesIsChiSquareSix) {
  std::mt19937 rng(4242);
  const Mat6 C_live = randomCovariance(rng, 5e-4, 1e-3);  // optical tracker class: 0.5 mm, 1 mrad
  const Mat6 C_exp = randomCovariance(rng, 3e-4, 2e-3);
  const Mat6 L_live = C_live.llt().matrixL(), L_exp = C_exp.llt().matrixL();
  const int kDraws = 100000;
  const double thr95 = chi2inv(0.95, 6), thr99 = chi2inv(0.99, 6);
  double sum_d2 = 0.0;
  int above95 = 0, above99 = 0;
  Mat6 Szz = Mat6::Zero();
  Mat6 C_predicted = Mat6::Zero();
  for (int i = 0; i < kDraws; ++i) {
    const Pose pl = perturb(kTruth, draw(rng, L_live)), pe = perturb(kTruth, draw(rng, L_exp));
    const UncertainTransform live = UncertainTransform::fromMessage(pl.R, pl.t, C_live);
    const UncertainTransform expected = UncertainTransform::fromMessage(pe.R, pe.t, C_exp);
    const TransformDiscrepancy d = transformDiscrepancy(live, expected);
    sum_d2 += d.d2;
    above95 += d.d2 > thr95;
    above99 += d.d2 > thr99;
    Szz += d.z * d.z.transpose();
    if (i == 0) C_predicted = d.covariance;
  }
  const double mean = sum_d2 / kDraws, f95 = double(above95) / kDraws, f99 = double(above99) / kDraws;
  const double rel_cov = relativeFrobenius(C_predicted, Szz / kDraws);
  std::printf("[ MC       ] d2 mean %.4f (chi2(6): 6), P(d2 > chi2inv(.95,6)) %.4f, P(d2 > chi2inv(.99,6)) %.4f, "
              "C_zz vs empirical %.4f\n", mean, f95, f99, rel_cov);
  EXPECT_NEAR(mean, 6.0, 0.06);  // 1 %; the standard error of the mean is 0.011
  EXPECT_NEAR(f95, 0.05, 0.005);
  EXPECT_NEAR(f99, 0.01, 0.002);
  EXPECT_LT(rel_cov, 0.03);
}

TEST(DiscrepancyMonteCarlo, ABumpOfThreeSmallestDetectableSizesIsDetected) {
  std::mt19937 rng(777);
  const Mat6 C_live = randomCovariance(rng, 5e-4, 1e-3);
  const Mat6 C_exp = randomCovariance(rng, 2.5e-4, 5e-4);
  const Mat6 L_live = C_live.llt().matrixL(), L_exp = C_exp.llt().matrixL();
  const int kDraws = 20000;
  // Directions: a translation along (1, 1, 0)/sqrt 2 of frame a, and a rotation about a's y.
  const Vec6 directions[2] = {diag6(1, 1, 0, 0, 0, 0).normalized(), diag6(0, 0, 0, 0, 1, 0)};
  for (const Vec6& u : directions) {
    const double s_min = smallestDetectableChange(C_live + C_exp, u, 0.95);
    for (double multiple : {0.0, 1.0, 3.0}) {
      // The live relation moved by multiple * s_min along u (message convention, frame a).
      const Pose moved = perturb(kTruth, multiple * s_min * u);
      int detected = 0;
      for (int i = 0; i < kDraws; ++i) {
        const Pose pl = perturb(moved, draw(rng, L_live)), pe = perturb(kTruth, draw(rng, L_exp));
        const TransformDiscrepancy d = transformDiscrepancy(UncertainTransform::fromMessage(pl.R, pl.t, C_live),
                                                            UncertainTransform::fromMessage(pe.R, pe.t, C_exp));
        detected += !d.consistent;
      }
      const double rate = double(detected) / kDraws;
      std::printf("[ MC       ] bump %.0fx s_min = %.3g along [%s], detection rate %.4f\n", multiple,
                  multiple * s_min, u.head<3>().isZero() ? "rotation y" : "translation (1,1,0)", rate);
      if (multiple == 0.0) {
        EXPECT_NEAR(rate, 0.05, 0.006);
      }
      // At s_min, d2 is noncentral chi2(6, lambda = threshold): P(d2 > threshold) = 0.7621 (scipy ncx2.sf).
      if (multiple == 1.0) {
        EXPECT_NEAR(rate, 0.7621, 0.015);
      }
      if (multiple == 3.0) {
        EXPECT_GE(rate, 0.999);  // lambda = 9 threshold: P = 1 - 4e-14
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Fusion

TEST(Fusion, OneDimensionalDiagonalCaseIsTheOptimalLinearEstimator) {
  // Every component independent of the others (diagonal covariances). Per component, two measurements with
  // variances s1^2 = 1, s2^2 = 4 (mm^2 or mrad^2) and covariance c12:
  //   optimal weight on y = (s1^2 - c12) / (s1^2 + s2^2 - 2 c12), variance (s1^2 s2^2 - c12^2) / (s1^2 + s2^2 - 2 c12).
  // Independent: weight 1/5 = 0.2, variance 4/5 = 0.8. c12 = 0.5 (rho = 0.25): weight 0.5/4 = 0.125,
  // variance (4 - 0.25)/4 = 0.9375.
  const Mat6 C1 = 1e-6 * Mat6::Identity(), C2 = 4e-6 * Mat6::Identity();
  const Vec3 dt(1e-3, -2e-3, 4e-3);
  const Vec3 dtheta(0, 0, 1e-3);
  const UncertainTransform x = UncertainTransform::fromMessage(kTruth.R, kTruth.t, C1);
  const UncertainTransform y = UncertainTransform::fromMessage(expSO3(dtheta) * kTruth.R, kTruth.t + dt, C2);
  struct Case {
    Mat6 C12;
    double weight, variance;
  };
  for (const Case& c : {Case{Mat6::Zero(), 0.2, 0.8e-6}, Case{0.5e-6 * Mat6::Identity(), 0.125, 0.9375e-6}}) {
    const UncertainTransform f = c.C12.isZero() ? fuseEstimates(x, y) : fuseEstimates(x, y, c.C12);
    EXPECT_LE((f.messageCovariance() - c.variance * Mat6::Identity()).cwiseAbs().maxCoeff(), 1e-18);
    EXPECT_LE((f.translation() - (kTruth.t + c.weight * dt)).norm(), 1e-15);
    EXPECT_LE((f.rotation() - expSO3(c.weight * dtheta) * kTruth.R).norm(), 1e-14);
  }
  // The information form of the independent case: (C1^-1 + C2^-1)^-1.
  std::mt19937 rng(5);
  const Mat6 A = randomCovariance(rng, 5e-4, 1e-3), B = randomCovariance(rng, 2e-4, 3e-3);
  const Mat6 info = (A.inverse() + B.inverse()).inverse();
  const UncertainTransform f = fuseEstimates(UncertainTransform::fromMessage(kTruth.R, kTruth.t, A),
                                             UncertainTransform::fromMessage(kTruth.R, kTruth.t, B));
  EXPECT_LT(relativeFrobenius(f.messageCovariance(), info), 1e-9);
}

TEST(Fusion, AnExactEstimateWinsAndTwoExactDifferentOnesAreAnError) {
  std::mt19937 rng(6);
  const Mat6 C = randomCovariance(rng, 5e-4, 1e-3);
  const UncertainTransform noisy = UncertainTransform::fromMessage(kTruth.R, kTruth.t, C);
  const Pose other = perturb(kTruth, diag6(1e-3, 0, -1e-3, 2e-3, 0, 0));
  const UncertainTransform exact(other.R, other.t);
  for (const UncertainTransform& f : {fuseEstimates(noisy, exact), fuseEstimates(exact, noisy)}) {
    EXPECT_LE((f.translation() - other.t).norm(), 1e-15);
    EXPECT_LE((f.rotation() - other.R).norm(), 1e-14);
    EXPECT_LE(f.messageCovariance().cwiseAbs().maxCoeff(), 1e-20);
  }
  // Exact in complementary blocks: translation from the estimate exact in translation, rotation from the other.
  const Mat6 C_rot_only = diag6(0, 0, 0, 1e-6, 1e-6, 1e-6).asDiagonal();
  const Mat6 C_trans_only = diag6(1e-6, 1e-6, 1e-6, 0, 0, 0).asDiagonal();
  const UncertainTransform exact_t = UncertainTransform::fromMessage(kTruth.R, kTruth.t, C_rot_only);
  const UncertainTransform exact_R = UncertainTransform::fromMessage(other.R, other.t, C_trans_only);
  const UncertainTransform f = fuseEstimates(exact_t, exact_R);
  EXPECT_LE((f.translation() - kTruth.t).norm(), 1e-15);
  EXPECT_LE((f.rotation() - other.R).norm(), 1e-14);
  EXPECT_LE(f.messageCovariance().cwiseAbs().maxCoeff(), 1e-20);
  // Two exact estimates: equal is fine, different is an error that says by how much.
  const UncertainTransform f_same = fuseEstimates(exact, UncertainTransform(other.R, other.t));
  EXPECT_LE((f_same.translation() - other.t).norm(), 1e-15);
  EXPECT_THROW(fuseEstimates(exact, UncertainTransform(kTruth.R, kTruth.t)), DegenerateInputError);
  // Both exact in rotation only, with different rotations: also an error.
  try {
    fuseEstimates(exact_R, UncertainTransform::fromMessage(kTruth.R, kTruth.t, C_trans_only));
    ADD_FAILURE() << "fused two estimates exact in rotation with different rotations";
  } catch (const DegenerateInputError& e) {
    EXPECT_NE(std::string(e.what()).find("exact"), std::string::npos) << e.what();
  }
  // An estimate fused with itself, fully correlated, gains nothing.
  const UncertainTransform f_self = fuseEstimates(noisy, noisy, C);
  EXPECT_LE((f_self.translation() - kTruth.t).norm(), 1e-15);
  EXPECT_LT(relativeFrobenius(f_self.messageCovariance(), C), 1e-12);
  // Independent self-fusion halves the covariance.
  EXPECT_LT(relativeFrobenius(fuseEstimates(noisy, noisy).messageCovariance(), 0.5 * C), 1e-12);
  expectInvalidNaming([&] { fuseEstimates(noisy, noisy, 2.0 * C); }, "cross-covariance");
}

namespace {

struct FusionStats {
  Mat6 predicted = Mat6::Zero();  // fused covariance (the same every draw)
  Mat6 empirical = Mat6::Zero();
  Vec6 mean_error = Vec6::Zero();
};

// Fuses kDraws pairs of estimates m1 = a + s, m2 = b + s (s shared: C12 = C_s) of kTruth.
FusionStats fusionMonteCarlo(std::mt19937& rng, const Mat6& Ca, const Mat6& Cb, const Mat6& Cs, bool use_cross,
                             int draws) {
  const Mat6 La = Ca.llt().matrixL(), Lb = Cb.llt().matrixL();
  Mat6 Ls = Mat6::Zero();
  if (!Cs.isZero()) Ls = Cs.llt().matrixL();
  const Mat6 C1 = Ca + Cs, C2 = Cb + Cs;
  FusionStats st;
  for (int i = 0; i < draws; ++i) {
    const Vec6 shared = Ls * draw(rng, Mat6::Identity());
    const Pose p1 = perturb(kTruth, draw(rng, La) + shared), p2 = perturb(kTruth, draw(rng, Lb) + shared);
    const UncertainTransform x = UncertainTransform::fromMessage(p1.R, p1.t, C1);
    const UncertainTransform y = UncertainTransform::fromMessage(p2.R, p2.t, C2);
    const UncertainTransform f = use_cross ? fuseEstimates(x, y, Cs) : fuseEstimates(x, y);
    const Vec6 e = errorOf(f, kTruth);
    st.empirical += e * e.transpose();
    st.mean_error += e;
    st.predicted += f.messageCovariance();
  }
  st.empirical /= draws;
  st.mean_error /= draws;
  st.predicted /= draws;
  return st;
}

void expectUnbiased(const FusionStats& st, int draws) {
  for (int k = 0; k < 6; ++k) {
    const double standard_error = std::sqrt(st.empirical(k, k) / draws);
    EXPECT_LE(std::abs(st.mean_error[k]), 3.0 * standard_error) << "component " << k;
  }
}

}  // namespace

TEST(FusionMonteCarlo, IndependentEstimates) {
  std::mt19937 rng(9001);
  const Mat6 C1 = randomCovariance(rng, 5e-4, 1e-3), C2 = randomCovariance(rng, 3e-4, 2e-3);
  const int kDraws = 100000;
  const FusionStats st = fusionMonteCarlo(rng, C1, C2, Mat6::Zero(), false, kDraws);
  const double rel = relativeFrobenius(st.predicted, st.empirical);
  std::printf("[ MC       ] independent fusion: fused covariance vs empirical %.4f, mean error / SE [", rel);
  for (int k = 0; k < 6; ++k) std::printf(" %.2f", st.mean_error[k] / std::sqrt(st.empirical(k, k) / kDraws));
  std::printf(" ]\n");
  EXPECT_LT(rel, 0.03);
  expectUnbiased(st, kDraws);
  // Better than either input: C1 - C and C2 - C are positive semi-definite.
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<Mat6>(C1 - st.predicted).eigenvalues().minCoeff(), -1e-18);
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<Mat6>(C2 - st.predicted).eigenvalues().minCoeff(), -1e-18);
}

TEST(FusionMonteCarlo, CorrelatedEstimatesWithASharedErrorComponent) {
  std::mt19937 rng(9002);
  // Each estimate: its own error plus a shared one of comparable size (e.g. the same reference body).
  const Mat6 Ca = randomCovariance(rng, 4e-4, 1e-3), Cb = randomCovariance(rng, 3e-4, 1.5e-3);
  const Mat6 Cs = randomCovariance(rng, 3e-4, 1e-3);
  const int kDraws = 100000;
  const FusionStats st = fusionMonteCarlo(rng, Ca, Cb, Cs, true, kDraws);
  const double rel = relativeFrobenius(st.predicted, st.empirical);
  // Ignoring the correlation: the claimed covariance is too small for the estimates it produces.
  const FusionStats naive = fusionMonteCarlo(rng, Ca, Cb, Cs, false, kDraws);
  const double rel_naive = relativeFrobenius(naive.predicted, naive.empirical);
  std::printf("[ MC       ] correlated fusion: fused covariance vs empirical %.4f (ignoring the correlation: %.4f), "
              "mean error / SE [", rel, rel_naive);
  for (int k = 0; k < 6; ++k) std::printf(" %.2f", st.mean_error[k] / std::sqrt(st.empirical(k, k) / kDraws));
  std::printf(" ]\n");
  EXPECT_LT(rel, 0.03);
  expectUnbiased(st, kDraws);
  EXPECT_GT(rel_naive, 0.2);
  EXPECT_LT(naive.predicted.trace(), 0.8 * naive.empirical.trace());
  // The correlated fusion is the better estimator: its actual error is smaller than the naive one's.
  EXPECT_LT(st.empirical.trace(), naive.empirical.trace());
}

// ---------------------------------------------------------------------------------------------------------------
// Landmark verification

TEST(Landmark, HandComputedFigures) {
  // Sigma_measured = diag(1, 4, 9) mm^2, landmark_rms^2 = 3 mm^2 (1 mm^2 per axis); offset (1, 2, 2) mm.
  //   distance = 3 mm, predicted_rms = sqrt(14 + 3) mm, bound = sqrt(7.814728 * (9 + 1)) mm = 8.840095 mm.
  const Mat3 S = Vec3(1e-6, 4e-6, 9e-6).asDiagonal();
  const Vec3 landmark(0.05, -0.02, 0.3);
  const Vec3 measured = landmark + Vec3(1e-3, 2e-3, -2e-3);
  const double rms = std::sqrt(3e-6);
  const LandmarkVerification v = verifyLandmark(measured, S, landmark, rms, 0.95);
  EXPECT_NEAR(v.distance, 3e-3, 1e-15);
  EXPECT_NEAR(v.predicted_rms, std::sqrt(17e-6), 1e-15);
  EXPECT_NEAR(v.bound, std::sqrt(7.814728 * 10e-6), 1e-9);
  EXPECT_NEAR(v.bound, 8.840095e-3, 1e-9);
  EXPECT_TRUE(v.consistent);
  EXPECT_EQ(v.confidence, 0.95);
  // 9 mm away: outside the 95 % bound (8.84 mm), inside the 99 % one (sqrt(11.344867 * 10) = 10.65 mm).
  const Vec3 far = landmark + Vec3(0, 0, 9e-3);
  EXPECT_FALSE(verifyLandmark(far, S, landmark, rms, 0.95).consistent);
  const LandmarkVerification v99 = verifyLandmark(far, S, landmark, rms, 0.99);
  EXPECT_NEAR(v99.bound, std::sqrt(11.344867 * 10e-6), 1e-9);
  EXPECT_TRUE(v99.consistent);
  // Exact landmark, exact measurement: only an exact hit is consistent.
  EXPECT_TRUE(verifyLandmark(landmark, Mat3::Zero(), landmark, 0.0).consistent);
  EXPECT_FALSE(verifyLandmark(landmark + Vec3(1e-9, 0, 0), Mat3::Zero(), landmark, 0.0).consistent);
}

TEST(Landmark, BadInputNamesTheField) {
  const Mat3 S = 1e-6 * Mat3::Identity();
  const Vec3 p(0.1, 0.2, 0.3), nan3(std::nan(""), 0, 0);
  expectInvalidNaming([&] { verifyLandmark(nan3, S, p, 1e-3); }, "measured point");
  expectInvalidNaming([&] { verifyLandmark(p, S, nan3, 1e-3); }, "landmark");
  Mat3 bad = S;
  bad(0, 0) = std::nan("");
  expectInvalidNaming([&] { verifyLandmark(p, bad, p, 1e-3); }, "measured point covariance");
  expectInvalidNaming([&] { verifyLandmark(p, -S, p, 1e-3); }, "measured point covariance");
  // A landmark known to 1 km answers "consistent" for any tip: refused above 1 cm.
  for (double r : {-1e-3, std::nan(""), kInf, 1e3, 0.0101}) {
    expectInvalidNaming([&] { verifyLandmark(p, S, p, r); }, "landmark_rms");
  }
  EXPECT_NO_THROW(verifyLandmark(p, S, p, kMaxLandmarkRms));
  for (double c : {0.0, 1.0, 2.0, std::nan("")}) {
    expectInvalidNaming([&] { verifyLandmark(p, S, p, 1e-3, c); }, "confidence");
  }
}

TEST(Landmark, MonteCarloContainmentIsAtLeastTheConfidence) {
  // The measurement (anisotropic) and the landmark (isotropic, rms 0.5 mm) both err; the sphere of radius bound
  // holds the difference with probability >= confidence (it contains the confidence ellipsoid).
  std::mt19937 rng(31);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Mat3 Rm = rodrigues(Vec3(1, 2, 3), 0.7);
  const Mat3 S = Rm * Vec3(0.04e-6, 0.25e-6, 1e-6).asDiagonal() * Rm.transpose();
  const Mat3 L = S.llt().matrixL();
  const double rms = 0.5e-3;
  const Vec3 truth(0.01, 0.02, -0.1);
  const int kDraws = 100000;
  int consistent = 0;
  double sum_d2 = 0.0;
  for (int i = 0; i < kDraws; ++i) {
    const Vec3 measured = truth + L * Vec3(n01(rng), n01(rng), n01(rng));
    const Vec3 landmark = truth + (rms / std::sqrt(3.0)) * Vec3(n01(rng), n01(rng), n01(rng));
    const LandmarkVerification v = verifyLandmark(measured, S, landmark, rms, 0.95);
    consistent += v.consistent;
    sum_d2 += v.distance * v.distance;
  }
  const double fraction = double(consistent) / kDraws;
  const double rms_empirical = std::sqrt(sum_d2 / kDraws);
  const double rms_predicted = verifyLandmark(truth, S, truth, rms).predicted_rms;
  std::printf("[ MC       ] landmark: consistent fraction %.4f (>= 0.95), distance rms %.4g vs predicted %.4g\n",
              fraction, rms_empirical, rms_predicted);
  EXPECT_GE(fraction, 0.95);
  EXPECT_NEAR(rms_empirical / rms_predicted, 1.0, 0.01);
}
