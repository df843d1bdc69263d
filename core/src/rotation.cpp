#include "surgnav/core/rotation.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/SVD>

#include "surgnav/core/errors.h"

namespace surgnav {

Mat3 skew(const Vec3& v) {
  Mat3 S;
  S << 0.0, -v.z(), v.y(),
       v.z(), 0.0, -v.x(),
       -v.y(), v.x(), 0.0;
  return S;
}

Vec3 unskew(const Mat3& M) {
  return 0.5 * Vec3(M(2, 1) - M(1, 2), M(0, 2) - M(2, 0), M(1, 0) - M(0, 1));
}

void checkFinite(const Eigen::Ref<const Eigen::MatrixXd>& M, const std::string& what) {
  if (!M.allFinite()) {
    std::ostringstream s;
    s << what << " contains NaN or Inf: [" << M.transpose() << "]";
    throw InvalidInputError(s.str());
  }
}

void checkRotation(const Mat3& R, const std::string& what) {
  checkFinite(R, what);
  const double orthogonality = (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff();
  const double det = R.determinant();
  if (orthogonality > kRotationTolerance || std::abs(det - 1.0) > kRotationTolerance) {
    std::ostringstream s;
    s << what << " is not a rotation matrix: max|R^T R - I| = " << orthogonality << ", det = " << det
      << " (tolerance " << kRotationTolerance << "; re-orthonormalise measured matrices first)";
    throw InvalidInputError(s.str());
  }
}

Mat3 rodrigues(const Vec3& axis, double angle) {
  checkFinite(axis, "rodrigues axis");
  if (!std::isfinite(angle)) throw InvalidInputError("rodrigues angle is not finite");
  const double n = axis.norm();
  if (n < 1e-12) throw InvalidInputError("rodrigues axis has zero length");
  const Vec3 a = axis / n;
  const Mat3 K = skew(a);
  return Mat3::Identity() + std::sin(angle) * K + (1.0 - std::cos(angle)) * K * K;
}

Mat3 expSO3(const Vec3& w) {
  checkFinite(w, "rotation vector");
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  const Mat3 W = skew(w);
  double a, b;  // R = I + a W + b W^2, a = sin(t)/t, b = (1 - cos t)/t^2
  if (theta < 1e-4) {
    a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0;
    b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0;
  } else {
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  return Mat3::Identity() + a * W + b * W * W;
}

Vec3 logSO3(const Mat3& R) {
  checkRotation(R, "rotation matrix");
  const double c = std::clamp(0.5 * (R.trace() - 1.0), -1.0, 1.0);
  const Vec3 v = unskew(R);  // = sin(theta) * axis
  const double s = v.norm();
  const double theta = std::atan2(s, c);
  if (theta < 1e-4) {
    // theta/sin(theta) = 1 + theta^2/6 + ...
    return (1.0 + theta * theta / 6.0) * v;
  }
  if (c > -0.99) return (theta / s) * v;
  // Near pi the skew part vanishes: take the axis from the symmetric part, R + R^T - 2cI... Use
  // B = (R + R^T)/2 - c I = (1 - c) a a^T, and the column of B with the largest diagonal.
  const Mat3 B = 0.5 * (R + R.transpose()) - c * Mat3::Identity();
  int k;
  B.diagonal().maxCoeff(&k);
  Vec3 axis = B.col(k) / std::sqrt(B(k, k));
  axis.normalize();
  if (axis.dot(v) < 0.0) axis = -axis;  // sign from the (small) skew part, so theta in [0, pi]
  return theta * axis;
}

Mat3 cayley(const Vec3& c) {
  checkFinite(c, "Cayley vector");
  const Mat3 S = skew(c);
  return (Mat3::Identity() - S).inverse() * (Mat3::Identity() + S);
}

Vec3 inverseCayley(const Mat3& R) {
  checkRotation(R, "rotation matrix");
  const double theta = logSO3(R).norm();
  if (M_PI - theta < 1e-6) {
    std::ostringstream s;
    s << "inverse Cayley is undefined for a half turn: rotation angle " << theta
      << " rad is within 1e-6 of pi (the Cayley vector tan(theta/2) axis is infinite)";
    throw DegenerateInputError(s.str());
  }
  // skew(c) = (R - I)(R + I)^-1
  return unskew((R - Mat3::Identity()) * (R + Mat3::Identity()).inverse());
}

Mat3 matrixFromQuaternion(const Quat& q) {
  checkFinite(q.coeffs(), "quaternion");
  const double n = q.norm();
  if (std::abs(n - 1.0) > 1e-6) {
    std::ostringstream s;
    s << "quaternion (x, y, z, w) = (" << q.x() << ", " << q.y() << ", " << q.z() << ", " << q.w()
      << ") is not unit: norm " << n;
    throw InvalidInputError(s.str());
  }
  return q.normalized().toRotationMatrix();
}

Quat quaternionFromMatrix(const Mat3& R) {
  checkRotation(R, "rotation matrix");
  Quat q(R);
  q.normalize();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  return q;
}

Quat quaternionFromXyzw(double x, double y, double z, double w) { return Quat(w, x, y, z); }

Eigen::Vector4d quaternionToXyzw(const Quat& q) { return Eigen::Vector4d(q.x(), q.y(), q.z(), q.w()); }

Mat3 matrixFromRpy(double roll, double pitch, double yaw) {
  checkFinite(Vec3(roll, pitch, yaw), "roll-pitch-yaw");
  return (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll, Vec3::UnitX()))
      .toRotationMatrix();
}

Vec3 rpyFromMatrix(const Mat3& R) {
  checkRotation(R, "rotation matrix");
  // R = Rz(y) Ry(p) Rx(r): R(2,0) = -sin p, R(2,1) = cos p sin r, R(2,2) = cos p cos r,
  // R(1,0) = cos p sin y, R(0,0) = cos p cos y.
  const double sp = std::clamp(-R(2, 0), -1.0, 1.0);
  const double cp = std::hypot(R(0, 0), R(1, 0));
  const double pitch = std::atan2(sp, cp);
  if (cp > 1e-9) {
    return Vec3(std::atan2(R(2, 1), R(2, 2)), pitch, std::atan2(R(1, 0), R(0, 0)));
  }
  // Gimbal lock: only yaw - roll (pitch = +pi/2) or yaw + roll (pitch = -pi/2) is defined; set roll = 0.
  // With roll = 0: R(0,1) = -sin y (both signs of pitch), R(1,1) = cos y.
  return Vec3(0.0, pitch, std::atan2(-R(0, 1), R(1, 1)));
}

Mat3 orthonormalizeSvd(const Mat3& M) {
  checkFinite(M, "matrix to orthonormalise");
  Eigen::JacobiSVD<Mat3> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

Mat3 orthonormalizeCrossProduct(const Mat3& M) {
  checkFinite(M, "matrix to orthonormalise");
  const Vec3 a = M.col(0), b = M.col(1);
  if (a.norm() < 1e-12 || a.cross(b).norm() < 1e-12) {
    throw InvalidInputError("matrix to orthonormalise has a zero or parallel first two columns");
  }
  const Vec3 x = a.normalized();
  const Vec3 z = a.cross(b).normalized();
  const Vec3 y = z.cross(x);
  Mat3 R;
  R << x, y, z;
  return R;
}

double rotationAngleBetween(const Mat3& R1, const Mat3& R2) {
  checkRotation(R1, "first rotation");
  checkRotation(R2, "second rotation");
  return logSO3(orthonormalizeSvd(R1.transpose() * R2)).norm();
}

}  // namespace surgnav
