// Chi-square quantiles and CDF for any small dof (error_bounds.h): against tables, round trips, the 3-dof closed
// form, high-confidence accuracy, the integral of the density, and named errors for bad arguments.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "expect_invalid.h"

using namespace surgnav;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

TEST(ChiSquare, QuantilesAgreeWithTables) {
  // The values of the brief (standard tables), and more of the same tables (checked with scipy.stats.chi2.ppf).
  EXPECT_NEAR(chi2inv(0.95, 3), 7.814728, 1e-6);
  EXPECT_NEAR(chi2inv(0.95, 6), 12.591587, 1e-6);
  EXPECT_NEAR(chi2inv(0.99, 6), 16.811894, 1e-6);
  EXPECT_NEAR(chi2inv(0.95, 1), 3.841459, 1e-6);
  EXPECT_NEAR(chi2inv(0.95, 2), 5.991465, 1e-6);
  EXPECT_NEAR(chi2inv(0.99, 1), 6.634897, 1e-6);
  EXPECT_NEAR(chi2inv(0.95, 4), 9.487729, 1e-6);
  EXPECT_NEAR(chi2inv(0.95, 5), 11.070498, 1e-6);
  EXPECT_NEAR(chi2inv(0.999, 7), 24.321886, 1e-6);
  EXPECT_NEAR(chi2inv(0.01, 9), 2.087901, 1e-6);
  EXPECT_NEAR(chi2inv(0.95, 10), 18.307038, 1e-6);
  EXPECT_NEAR(chi2inv(0.5, 11), 10.340998, 1e-6);
  EXPECT_NEAR(chi2inv(0.5, 12), 11.340322, 1e-6);
  EXPECT_NEAR(chi2inv(0.95, 12), 21.026070, 1e-6);
  EXPECT_NEAR(chi2inv(0.99, 12), 26.216967, 1e-6);
  EXPECT_NEAR(chi2inv(0.05, 6), 1.635383, 1e-6);
  // Closed forms: dof 2 is exponential, x = -2 ln(1 - c); dof 1 is |N(0,1)|^2, x = (Phi^-1((1 + c)/2))^2.
  for (double c : {1e-6, 0.1, 0.5, 0.9, 0.999999}) {
    EXPECT_NEAR(chi2inv(c, 2), -2.0 * std::log1p(-c), 1e-12 * (1 - std::log1p(-c))) << c;
  }
  EXPECT_NEAR(chi2inv(0.6826894921370859, 1), 1.0, 1e-12);  // P(|Z| <= 1)
  EXPECT_NEAR(chi2inv(0.9544997361036416, 1), 4.0, 1e-12);  // P(|Z| <= 2)
}

TEST(ChiSquare, CdfOfTheQuantileRoundTripsForEveryDof) {
  int dofs[] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 25, 50, 99, 100};
  for (int dof : dofs) {
    for (double c : {1e-9, 1e-6, 0.01, 0.05, 0.3, 0.5, 0.5000001, 0.6827, 0.9, 0.95, 0.99, 0.999, 1 - 1e-9}) {
      const double x = chi2inv(c, dof);
      ASSERT_TRUE(std::isfinite(x) && x > 0.0) << "dof " << dof << " c " << c;
      const double F = chi2cdf(x, dof);
      EXPECT_NEAR(F, c, 1e-13) << "dof " << dof << " c " << c;
      if (c < 0.5) {
        EXPECT_NEAR(F / c, 1.0, 1e-10) << "relative, dof " << dof << " c " << c;
      }
      // Monotone: a slightly larger x has a larger CDF.
      EXPECT_GE(chi2cdf(x * (1 + 1e-6), dof), F);
    }
  }
}

TEST(ChiSquare, ThreeDofAgreesWithTheClosedForm) {
  for (double x : {1e-8, 1e-3, 0.1, 1.0, 2.365974, 4.0, 4.9, 5.1, 7.814728, 20.0, 60.0}) {
    EXPECT_NEAR(chi2cdf(x, 3), chi2cdf3(x), 1e-15) << x;
  }
  for (double c : {1e-6, 0.01, 0.3, 0.5, 0.6827, 0.9, 0.95, 0.99, 0.999}) {
    EXPECT_NEAR(chi2inv(c, 3), chi2inv3(c), 1e-12 * chi2inv3(c)) << c;
  }
  // Near 1 the general quantile solves the upper tail and keeps full precision, where chi2inv3 (Newton on the
  // CDF, left as it was) loses some: for the double 1 - 1e-9 the quantile is 44.841275388361258 (mpmath,
  // 40 digits); chi2inv3 is 2.3e-10 (relative) off it.
  EXPECT_NEAR(chi2inv(1 - 1e-9, 3), 44.841275388361258, 1e-14 * 44.84);
  EXPECT_NEAR(chi2inv3(1 - 1e-9), 44.841275388361258, 1e-9 * 44.84);
}

TEST(ChiSquare, HighConfidenceQuantilesAreAccurateToMachinePrecision) {
  // chi2inv(0.999, dof) from mpmath (regularised incomplete gamma at 40 digits, findroot).
  EXPECT_NEAR(chi2inv(0.999, 1), 10.827566170662731, 1e-13 * 10.83);
  EXPECT_NEAR(chi2inv(0.999, 6), 22.457744484825323, 1e-13 * 22.46);
  EXPECT_NEAR(chi2inv(0.999, 12), 32.909490407360210, 1e-13 * 32.91);
  EXPECT_NEAR(chi2inv(0.999, 50), 86.660815190403140, 1e-13 * 86.66);
}

TEST(ChiSquare, CdfEqualsTheIntegralOfTheDensity) {
  // Independent check: Simpson's rule on the density after x = u^2 (smooth at 0 for every dof, also dof 1):
  // P(x) = int_0^sqrt(x) 2 u f(u^2) du, f(x) = x^(a-1) e^(-x/2) / (2^a Gamma(a)), a = dof / 2.
  for (int dof = 1; dof <= 12; ++dof) {
    const double a = 0.5 * dof;
    auto integrand = [&](double u) {
      if (u == 0.0) return dof == 1 ? 2.0 / (std::sqrt(2.0) * std::tgamma(0.5)) : 0.0;
      return 2.0 * std::pow(u, 2.0 * a - 1.0) * std::exp(-0.5 * u * u) / (std::pow(2.0, a) * std::tgamma(a));
    };
    for (double x : {0.2, 1.0, 3.0, 6.0, 12.0, 30.0}) {
      const int n = 4000;  // even
      const double U = std::sqrt(x), h = U / n;
      double s = integrand(0.0) + integrand(U);
      for (int i = 1; i < n; ++i) s += (i % 2 ? 4.0 : 2.0) * integrand(i * h);
      EXPECT_NEAR(chi2cdf(x, dof), s * h / 3.0, 1e-11) << "dof " << dof << " x " << x;
    }
  }
}

TEST(ChiSquare, BadArgumentsAreRefusedByName) {
  for (int dof : {0, -1, kChi2MaxDof + 1}) {
    expectInvalidNaming([&] { chi2inv(0.95, dof); }, "degrees of freedom");
    expectInvalidNaming([&] { chi2cdf(1.0, dof); }, "degrees of freedom");
  }
  for (double c : {0.0, 1.0, -0.1, 1.1, std::nan("")}) expectInvalidNaming([&] { chi2inv(c, 6); }, "confidence");
  expectInvalidNaming([&] { chi2cdf(std::nan(""), 6); }, "argument x");
  EXPECT_EQ(chi2cdf(-1.0, 6), 0.0);
  EXPECT_EQ(chi2cdf(0.0, 1), 0.0);
  EXPECT_EQ(chi2cdf(kInf, 6), 1.0);
  EXPECT_EQ(chi2cdf(1e6, 100), 1.0);
}

TEST(ChiSquare, AnyDofAgreesWithTheExactQuantileAndGrowsPastTheTable) {
  for (int dof : {1, 6, 50, kChi2MaxDof}) EXPECT_EQ(chi2invAnyDof(0.999, dof), chi2inv(0.999, dof));
  // Wilson-Hilferty at the table's end against the exact value: the approximation's error there.
  const double k = 2.0 / (9.0 * kChi2MaxDof), z = 3.090232306167813;
  const double wh = kChi2MaxDof * std::pow(1.0 - k + z * std::sqrt(k), 3);
  EXPECT_NEAR(wh / chi2inv(0.999, kChi2MaxDof), 1.0, 1e-3);
  // Beyond it: increasing, and tending to the normal approximation dof + z sqrt(2 dof) as the skew fades.
  double previous = chi2inv(0.999, kChi2MaxDof);
  for (int dof : {101, 200, 1000, 100000}) {
    const double q = chi2invAnyDof(0.999, dof);
    EXPECT_GT(q, previous);
    EXPECT_NEAR(q / (dof + z * std::sqrt(2.0 * dof)), 1.0, 3.0 / std::sqrt(dof)) << dof;
    previous = q;
  }
}
