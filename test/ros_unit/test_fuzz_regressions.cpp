// Regression tests for what the libFuzzer targets found in the ROS layer (test/fuzz/fuzz_conversions.cpp,
// doc/reliability.md "Sanitizers and fuzzing"); each input is also a seed in test/fuzz/corpus/fuzz_conversions/.
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "surgnav/ros/conversions.h"

namespace surgnav {
namespace {

using namespace surgnav::ros_conv;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

boost::array<double, 36> diagonalCovariance(double translation, double rotation) {
  boost::array<double, 36> a{};
  for (int i = 0; i < 6; ++i) a[7 * i] = i < 3 ? translation : rotation;
  return a;
}

// Found by fuzz_conversions (seed regression-scaled-covariance-nan.bin): scaledCovariance passed a NaN entry of a
// message covariance through (the result was accepted and non-finite), and let a finite covariance overflow to Inf.
TEST(FuzzRegressions, ScaledCovarianceRefusesNonFiniteEntries) {
  for (const double bad : {kNaN, kInf, -kInf}) {
    for (const int index : {0, 7, 20, 35}) {
      boost::array<double, 36> a = diagonalCovariance(1e-6, 1e-4);
      a[index] = bad;
      EXPECT_THROW(scaledCovariance(a, 1.0), InvalidInputError) << "entry " << index << " = " << bad;
      EXPECT_THROW(scaledCovariance(a, 1e-3), InvalidInputError) << "entry " << index << " = " << bad;
    }
  }
}

TEST(FuzzRegressions, ScaledCovarianceRefusesOverflow) {
  const boost::array<double, 36> a = diagonalCovariance(1e300, 1e-4);
  try {
    scaledCovariance(a, 1e10);  // 1e300 * 1e20 = Inf
    FAIL() << "an overflowing scaled covariance was accepted";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("overflow"), std::string::npos) << e.what();
  }
  // The same covariance at a scale that does not overflow is scaled as before.
  const Mat6 C = scaledCovariance(a, 1e-3);
  EXPECT_DOUBLE_EQ(C(0, 0), 1e294);
  EXPECT_DOUBLE_EQ(C(3, 3), 1e-4);
}

geometry_msgs::Quaternion quaternionMsg(double x, double y, double z, double w) {
  geometry_msgs::Quaternion q;
  q.x = x;
  q.y = y;
  q.z = z;
  q.w = w;
  return q;
}

// Found by fuzz_conversions (seed regression-zero-quaternion-huge-tolerance.bin): a unit tolerance of 1 or more was
// taken as valid, so | |q| - 1 | <= tolerance admitted the zero quaternion (-0, -0, -0, -0), and the normalisation
// divided by 0: an accepted quaternion of NaNs (and a NaN rotation from toRigid).
TEST(FuzzRegressions, UnitToleranceOfOneOrMoreIsRefused) {
  const geometry_msgs::Quaternion zero = quaternionMsg(-0.0, -0.0, -0.0, -0.0);
  for (const double tolerance : {1.0, 1.5, 5.36312e156, kInf, kNaN, -1e-3}) {
    EXPECT_THROW(toUnitQuaternion(zero, "q", "orientation", tolerance), InvalidInputError) << tolerance;
    EXPECT_THROW(toUnitQuaternion(quaternionMsg(0, 0, 0, 1), "q", "orientation", tolerance), InvalidInputError)
        << tolerance;
    geometry_msgs::Pose p;
    p.orientation = zero;
    EXPECT_THROW(toRigid(p, "pose", 1.0, tolerance), InvalidInputError) << tolerance;
  }
  // Tolerances in [0, 1) work as before: near-unit quaternions are normalised, the zero quaternion is refused.
  const Quat q = toUnitQuaternion(quaternionMsg(0, 0, 0, 1.5), "q", "orientation", 0.9999);
  EXPECT_DOUBLE_EQ(q.w(), 1.0);
  EXPECT_THROW(toUnitQuaternion(zero, "q", "orientation", 0.9999), InvalidInputError);
  EXPECT_DOUBLE_EQ(toUnitQuaternion(quaternionMsg(0, 0, 0, 1), "q", "orientation", 0.0).w(), 1.0);
}

// Found by fuzz_conversions (seed regression-scaled-translation-overflow.bin): a finite position times a finite unit
// scale (a scene's unit_scale) overflowed to Inf, and toRigid accepted the non-finite translation.
TEST(FuzzRegressions, ToRigidRefusesATranslationThatOverflowsWhenScaled) {
  geometry_msgs::Pose p;
  p.position.x = 1e-22;
  p.position.y = 1e306;
  p.position.z = 5e-28;
  p.orientation.w = 1.0;
  try {
    toRigid(p, "pose of 'pointer'", 1e3);
    FAIL() << "an overflowing translation was accepted";
  } catch (const InvalidInputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("pose of 'pointer': position"), std::string::npos) << msg;
    EXPECT_NE(msg.find("overflows"), std::string::npos) << msg;
  }
  geometry_msgs::Transform tf;
  tf.translation.z = -std::numeric_limits<double>::max();
  tf.rotation.w = 1.0;
  EXPECT_THROW(toRigid(tf, "transform", 2.0), InvalidInputError);
  // Unscaled, or scaled down, the same numbers are finite and accepted.
  EXPECT_EQ(toRigid(p, "pose", 1.0).t.y(), 1e306);
  EXPECT_EQ(toRigid(tf, "transform", 1e-3).t.z(), -std::numeric_limits<double>::max() * 1e-3);
}

// Found by fuzz_conversions (seed regression-uncertain-transform-covariance-overflow.bin): a covariance with an entry
// near DBL_MAX passes checkCovariance (finite, symmetric, PSD), but rotated into the internal convention and back
// (messageCovariance(), what every service and topic publishes) it overflowed to Inf; toUncertainTransform accepted it.
TEST(FuzzRegressions, ToUncertainTransformRefusesACovarianceThatOverflowsWhenRotated) {
  geometry_msgs::Transform tf;
  const Quat q = Quat(0.9, 0.1, 0.3, 0.2).normalized();  // (w, x, y, z)
  tf.rotation = toQuaternionMsg(q);
  int refused = 0;
  for (int k = 0; k < 6; ++k) {
    boost::array<double, 36> cov{};
    cov[7 * k] = std::numeric_limits<double>::max();
    try {
      const UncertainTransform T = toUncertainTransform(tf, cov, "edge");
      EXPECT_TRUE(T.covariance().allFinite()) << "variance " << k;
      EXPECT_TRUE(T.messageCovariance().allFinite()) << "variance " << k;
    } catch (const InvalidInputError& e) {
      ++refused;
      EXPECT_NE(std::string(e.what()).find("edge: covariance overflows"), std::string::npos) << e.what();
    }
  }
  EXPECT_GT(refused, 0) << "none of the DBL_MAX variances overflowed: the regression is not exercised";
  // A large but ordinary covariance is accepted as before.
  boost::array<double, 36> cov{};
  for (int k = 0; k < 6; ++k) cov[7 * k] = 1e100;
  EXPECT_TRUE(toUncertainTransform(tf, cov, "edge").messageCovariance().allFinite());
}

}  // namespace
}  // namespace surgnav
