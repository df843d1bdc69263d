// One convention test over every rotation parameterisation (as kindr does): the same rotation, written in each
// parameterisation by its own definition, must give the same matrix; every matrix must be the ACTIVE rotation
// of the right-hand rule (Rz(+90 deg) takes x to y); composition about one axis adds angles; and each
// parameterisation's inverse map round-trips.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {

// Each traits struct writes "angle about axis k" by the parameterisation's own definition.
struct RodriguesP {
  struct P {
    Vec3 axis;
    double angle;
  };
  static P about(int k, double a) { return P{Vec3::Unit(k), a}; }
  static Mat3 matrix(const P& p) { return rodrigues(p.axis, p.angle); }
  static P fromMatrix(const Mat3& R) {
    const Vec3 w = logSO3(R);
    return w.norm() < 1e-300 ? P{Vec3::UnitX(), 0.0} : P{w.normalized(), w.norm()};
  }
  static constexpr double kMaxAngle = M_PI;
};

struct ExpP {
  using P = Vec3;
  static P about(int k, double a) { return a * Vec3::Unit(k); }
  static Mat3 matrix(const P& w) { return expSO3(w); }
  static P fromMatrix(const Mat3& R) { return logSO3(R); }
  static constexpr double kMaxAngle = M_PI;
};

struct CayleyP {
  using P = Vec3;
  static P about(int k, double a) { return std::tan(a / 2.0) * Vec3::Unit(k); }  // Rodrigues (Gibbs) vector
  static Mat3 matrix(const P& c) { return cayley(c); }
  static P fromMatrix(const Mat3& R) { return inverseCayley(R); }
  static constexpr double kMaxAngle = M_PI - 1e-3;  // a half turn has no Cayley vector
};

struct QuaternionP {
  using P = Quat;
  static P about(int k, double a) {  // Hamilton: w = cos(a/2), (x, y, z) = sin(a/2) axis, stored x y z w
    const Vec3 v = std::sin(a / 2.0) * Vec3::Unit(k);
    return quaternionFromXyzw(v.x(), v.y(), v.z(), std::cos(a / 2.0));
  }
  static Mat3 matrix(const P& q) { return matrixFromQuaternion(q); }
  static P fromMatrix(const Mat3& R) { return quaternionFromMatrix(R); }
  static constexpr double kMaxAngle = M_PI;
};

struct RpyP {
  using P = Vec3;  // (roll, pitch, yaw): R = Rz(yaw) Ry(pitch) Rx(roll)
  static P about(int k, double a) {
    Vec3 r = Vec3::Zero();
    r(k) = a;
    return r;
  }
  static Mat3 matrix(const P& r) { return matrixFromRpy(r(0), r(1), r(2)); }
  static P fromMatrix(const Mat3& R) { return rpyFromMatrix(R); }
  static constexpr double kMaxAngle = M_PI;
};

/// The textbook active rotation by a about axis k.
Mat3 textbook(int k, double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  if (k == 0) R << 1, 0, 0, 0, c, -s, 0, s, c;
  if (k == 1) R << c, 0, s, 0, 1, 0, -s, 0, c;
  if (k == 2) R << c, -s, 0, s, c, 0, 0, 0, 1;
  return R;
}

template <class T>
class RotationConventions : public ::testing::Test {};
using Parameterisations = ::testing::Types<RodriguesP, ExpP, CayleyP, QuaternionP, RpyP>;
TYPED_TEST_SUITE(RotationConventions, Parameterisations);

}  // namespace

TYPED_TEST(RotationConventions, AboutEachAxisIsTheTextbookActiveRotation) {
  for (int k = 0; k < 3; ++k) {
    for (const double a : {-2.5, -1.0, -0.1, 0.0, 0.3, M_PI / 2, 2.0, 3.0}) {
      if (std::abs(a) > TypeParam::kMaxAngle) continue;
      EXPECT_LE((TypeParam::matrix(TypeParam::about(k, a)) - textbook(k, a)).cwiseAbs().maxCoeff(), 1e-14)
          << "axis " << k << ", angle " << a;
    }
  }
  // The right-hand rule: +90 deg about z takes x to y, about x takes y to z, about y takes z to x.
  EXPECT_LE((TypeParam::matrix(TypeParam::about(2, M_PI / 2)) * Vec3::UnitX() - Vec3::UnitY()).norm(), 1e-15);
  EXPECT_LE((TypeParam::matrix(TypeParam::about(0, M_PI / 2)) * Vec3::UnitY() - Vec3::UnitZ()).norm(), 1e-15);
  EXPECT_LE((TypeParam::matrix(TypeParam::about(1, M_PI / 2)) * Vec3::UnitZ() - Vec3::UnitX()).norm(), 1e-15);
}

TYPED_TEST(RotationConventions, CompositionAboutOneAxisAddsAngles) {
  for (int k = 0; k < 3; ++k) {
    const Mat3 R = TypeParam::matrix(TypeParam::about(k, 0.4)) * TypeParam::matrix(TypeParam::about(k, 0.9));
    EXPECT_LE((R - TypeParam::matrix(TypeParam::about(k, 1.3))).cwiseAbs().maxCoeff(), 1e-14) << "axis " << k;
  }
}

TYPED_TEST(RotationConventions, InverseMapRoundTripsRandomRotations) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Vec3 axis = Vec3(u(rng), u(rng), u(rng)).normalized();
    const double angle = std::abs(u(rng)) * TypeParam::kMaxAngle;
    const Mat3 R = rodrigues(axis, angle);
    const Mat3 back = TypeParam::matrix(TypeParam::fromMatrix(R));
    EXPECT_LE((back - R).cwiseAbs().maxCoeff(), 1e-12) << "axis " << axis.transpose() << ", angle " << angle;
  }
}
