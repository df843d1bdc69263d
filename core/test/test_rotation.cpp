// Rotation conventions with hand-computed answers, round trips over the whole range, and bad input.
#include <gtest/gtest.h>

#include <random>

#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {
void expectMatrixNear(const Mat3& A, const Mat3& B, double tol) {
  EXPECT_LE((A - B).cwiseAbs().maxCoeff(), tol) << "A =\n" << A << "\nB =\n" << B;
}

// Random rotation vector with a given angle (rad).
Vec3 randomRotationVector(std::mt19937& rng, double angle) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Vec3(n(rng), n(rng), n(rng)).normalized() * angle;
}
}  // namespace

TEST(RotationConvention, QuarterPiAboutZHasTheseColumns) {
  // The image of x is (cos, sin, 0), of y is (-sin, cos, 0): the columns of R are the rotated axes.
  const double c = std::sqrt(0.5);
  Mat3 expected;
  expected << c, -c, 0,
              c,  c, 0,
              0,  0, 1;
  expectMatrixNear(rodrigues(Vec3::UnitZ(), M_PI / 4), expected, 1e-15);
  expectMatrixNear(expSO3(Vec3(0, 0, M_PI / 4)), expected, 1e-15);
  expectMatrixNear(matrixFromRpy(0, 0, M_PI / 4), expected, 1e-15);
  const Vec3 x_rotated = rodrigues(Vec3::UnitZ(), M_PI / 4) * Vec3::UnitX();
  EXPECT_NEAR(x_rotated.x(), c, 1e-15);
  EXPECT_NEAR(x_rotated.y(), c, 1e-15);
}

TEST(RotationConvention, RollPitchYawIsRzRyRx) {
  // roll = pi/2 about x first, then yaw = pi/2 about z (fixed axes): x -> x -> y; y -> z -> z; z -> -y -> x.
  Mat3 expected;
  expected << 0, 0, 1,
              1, 0, 0,
              0, 1, 0;
  expectMatrixNear(matrixFromRpy(M_PI / 2, 0, M_PI / 2), expected, 1e-15);
  const double r = 0.1, p = -0.4, y = 1.3;
  const Mat3 Rx = rodrigues(Vec3::UnitX(), r), Ry = rodrigues(Vec3::UnitY(), p), Rz = rodrigues(Vec3::UnitZ(), y);
  expectMatrixNear(matrixFromRpy(r, p, y), Rz * Ry * Rx, 1e-15);
  const Vec3 rpy = rpyFromMatrix(Rz * Ry * Rx);
  EXPECT_NEAR(rpy.x(), r, 1e-14);
  EXPECT_NEAR(rpy.y(), p, 1e-14);
  EXPECT_NEAR(rpy.z(), y, 1e-14);
}

TEST(RotationConvention, QuaternionStorageIsXyzw) {
  // Rotation by pi/2 about z: q = (x, y, z, w) = (0, 0, sin(pi/4), cos(pi/4)).
  const double s = std::sqrt(0.5);
  const Quat q = quaternionFromXyzw(0, 0, s, s);
  EXPECT_DOUBLE_EQ(q.w(), s);
  EXPECT_DOUBLE_EQ(q.z(), s);
  EXPECT_DOUBLE_EQ(q.x(), 0.0);
  expectMatrixNear(matrixFromQuaternion(q), rodrigues(Vec3::UnitZ(), M_PI / 2), 1e-15);
  const Eigen::Vector4d xyzw = quaternionToXyzw(quaternionFromMatrix(rodrigues(Vec3::UnitX(), M_PI / 2)));
  EXPECT_NEAR(xyzw[0], s, 1e-15);
  EXPECT_NEAR(xyzw[1], 0.0, 1e-15);
  EXPECT_NEAR(xyzw[2], 0.0, 1e-15);
  EXPECT_NEAR(xyzw[3], s, 1e-15);
}

TEST(RotationConvention, SkewIsTheCrossProduct) {
  const Vec3 a(0.3, -1.2, 2.0), b(-0.7, 0.4, 1.1);
  EXPECT_LE((skew(a) * b - a.cross(b)).norm(), 1e-15);
  EXPECT_LE((unskew(skew(a)) - a).norm(), 1e-15);
}

TEST(RotationRoundTrip, ExpLogOverTheWholeRangeIncludingNearPi) {
  std::mt19937 rng(12345);
  std::vector<double> angles = {0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.1, 1.0, 2.0, 3.0, M_PI - 1e-3, M_PI - 1e-5,
                                M_PI - 1e-6, M_PI - 1e-7, M_PI};
  std::uniform_real_distribution<double> u(0.0, M_PI);
  for (int i = 0; i < 200; ++i) angles.push_back(u(rng));
  for (double angle : angles) {
    for (int k = 0; k < 5; ++k) {
      const Vec3 w = randomRotationVector(rng, angle);
      const Mat3 R = expSO3(w);
      const Vec3 w2 = logSO3(R);
      expectMatrixNear(expSO3(w2), R, 1e-12);
      EXPECT_NEAR(w2.norm(), angle, 1e-9) << "angle " << angle;
      if (angle < M_PI - 1e-6) {
        EXPECT_LE((w2 - w).norm(), 1e-8) << "angle " << angle;
      }
    }
  }
}

TEST(RotationRoundTrip, ExpMatchesRodrigues) {
  std::mt19937 rng(7);
  for (int i = 0; i < 100; ++i) {
    const Vec3 w = randomRotationVector(rng, 0.03 * i);
    if (w.norm() == 0.0) continue;
    expectMatrixNear(expSO3(w), rodrigues(w, w.norm()), 1e-14);
  }
}

TEST(RotationRoundTrip, CayleyRoundTripAndHalfTurnRefused) {
  std::mt19937 rng(99);
  for (double angle : {0.0, 1e-6, 0.5, 1.5, 2.5, 3.1, M_PI - 1e-4}) {
    const Vec3 w = randomRotationVector(rng, angle);
    const Mat3 R = expSO3(w);
    const Vec3 c = inverseCayley(R);
    if (angle > 0.0) {
      EXPECT_NEAR(c.norm(), std::tan(angle / 2), 1e-6 * std::max(1.0, std::tan(angle / 2)));
    }
    expectMatrixNear(cayley(c), R, 1e-10);
  }
  try {
    inverseCayley(rodrigues(Vec3(1, 2, 3), M_PI));
    FAIL() << "half turn accepted";
  } catch (const DegenerateInputError& e) {
    EXPECT_NE(std::string(e.what()).find("half turn"), std::string::npos) << e.what();
  }
}

TEST(RotationRoundTrip, QuaternionSignAmbiguity) {
  std::mt19937 rng(3);
  for (int i = 0; i < 100; ++i) {
    const Mat3 R = expSO3(randomRotationVector(rng, 0.031 * i));
    const Quat q = quaternionFromMatrix(R);
    EXPECT_GE(q.w(), 0.0);
    const Quat minus_q(-q.w(), -q.x(), -q.y(), -q.z());
    expectMatrixNear(matrixFromQuaternion(q), R, 1e-14);
    expectMatrixNear(matrixFromQuaternion(minus_q), R, 1e-14);
  }
}

TEST(RotationRoundTrip, RollPitchYawAtGimbalLockGivesAnEquivalentRotation) {
  for (double pitch : {M_PI / 2, -M_PI / 2}) {
    for (double roll : {-2.0, 0.0, 0.4, 3.0}) {
      for (double yaw : {-1.0, 0.0, 0.7, 2.9}) {
        const Mat3 R = matrixFromRpy(roll, pitch, yaw);
        const Vec3 rpy = rpyFromMatrix(R);
        EXPECT_NEAR(rpy.y(), pitch, 1e-7);
        expectMatrixNear(matrixFromRpy(rpy.x(), rpy.y(), rpy.z()), R, 1e-12);
      }
    }
  }
}

TEST(RotationRoundTrip, RollPitchYawGeneric) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> a(-M_PI, M_PI), b(-M_PI / 2 + 1e-3, M_PI / 2 - 1e-3);
  for (int i = 0; i < 200; ++i) {
    const double r = a(rng), p = b(rng), y = a(rng);
    const Vec3 rpy = rpyFromMatrix(matrixFromRpy(r, p, y));
    EXPECT_NEAR(rpy.x(), r, 1e-9);
    EXPECT_NEAR(rpy.y(), p, 1e-9);
    EXPECT_NEAR(rpy.z(), y, 1e-9);
  }
}

TEST(Renormalisation, SvdAndCrossProductRestoreARotation) {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 5e-4);  // as in the PLUS recordings
  for (int i = 0; i < 50; ++i) {
    const Mat3 R = expSO3(randomRotationVector(rng, 0.05 * i));
    Mat3 M = R;
    for (int k = 0; k < 9; ++k) M(k) += noise(rng);
    for (const Mat3& Rn : {orthonormalizeSvd(M), orthonormalizeCrossProduct(M)}) {
      EXPECT_LE((Rn.transpose() * Rn - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-14);
      EXPECT_NEAR(Rn.determinant(), 1.0, 1e-14);
      EXPECT_LE(rotationAngleBetween(Rn, R), 5e-3);
    }
    // The SVD projection is the nearest rotation: never farther from M than R is (Frobenius).
    EXPECT_LE((orthonormalizeSvd(M) - M).norm(), (R - M).norm() + 1e-15);
  }
  // The cross-product method keeps the direction of the first column.
  Mat3 M = Mat3::Identity();
  M(1, 0) = 0.01;
  EXPECT_LE((orthonormalizeCrossProduct(M).col(0) - M.col(0).normalized()).norm(), 1e-15);
}

TEST(RotationAngle, BetweenTwoRotations) {
  const Mat3 A = rodrigues(Vec3(1, 1, 0), 0.3);
  EXPECT_NEAR(rotationAngleBetween(A, A * rodrigues(Vec3(0, 0, 1), 0.25)), 0.25, 1e-14);
  EXPECT_NEAR(rotationAngleBetween(A, A), 0.0, 1e-7);
  EXPECT_NEAR(rotationAngleBetween(Mat3::Identity(), rodrigues(Vec3::UnitY(), M_PI)), M_PI, 1e-12);
}

TEST(RotationBadInput, NaNNonOrthonormalAndNonUnitAreRefusedByName) {
  Mat3 bad = Mat3::Identity();
  bad(0, 1) = std::nan("");
  EXPECT_THROW(logSO3(bad), InvalidInputError);
  try {
    Mat3 scaled = 1.01 * Mat3::Identity();
    logSO3(scaled);
    FAIL();
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("not a rotation"), std::string::npos) << e.what();
  }
  Mat3 reflection = Mat3::Identity();
  reflection(2, 2) = -1;
  EXPECT_THROW(quaternionFromMatrix(reflection), InvalidInputError);
  EXPECT_THROW(matrixFromQuaternion(Quat(1.1, 0, 0, 0)), InvalidInputError);
  EXPECT_THROW(expSO3(Vec3(std::numeric_limits<double>::infinity(), 0, 0)), InvalidInputError);
  EXPECT_THROW(rodrigues(Vec3::Zero(), 1.0), InvalidInputError);
  EXPECT_THROW(matrixFromRpy(0, std::nan(""), 0), InvalidInputError);
}
