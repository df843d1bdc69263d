// Rotations in SO(3): the parameterisations of the course notes' "Rotations" slides.
//
// Conventions (doc/conventions.md): angles in radians; Hamilton quaternions; the exponential map
// R = Exp(w) rotates by |w| about w/|w|; roll-pitch-yaw is R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes
// x, then y, then z). Every function that takes a rotation checks it (finite, orthonormal, det +1) and
// throws InvalidInputError naming the argument otherwise.
#pragma once

#include <string>

#include "surgnav/core/types.h"

namespace surgnav {

/// Tolerance on |R^T R - I| (max abs entry) and |det R - 1| accepted as a rotation matrix.
constexpr double kRotationTolerance = 1e-6;

/// skew(v) w = v x w.
Mat3 skew(const Vec3& v);
/// Inverse of skew: the vector of the skew-symmetric part of M, (M - M^T)/2.
Vec3 unskew(const Mat3& M);

/// Rodrigues' formula: rotation by `angle` (rad) about `axis` (normalised here; must be non-zero).
Mat3 rodrigues(const Vec3& axis, double angle);

/// Exponential of SO(3): rotation vector w (rad) -> R. Accurate for |w| -> 0 (Taylor series).
Mat3 expSO3(const Vec3& w);
/// Logarithm of SO(3): R -> w with |w| in [0, pi]. Accurate near 0 and near pi (axis from the symmetric
/// part of R there, where the skew part vanishes).
Vec3 logSO3(const Mat3& R);

/// Cayley transform: Rodrigues vector c = tan(theta/2) * axis -> R = (I - skew(c))^-1 (I + skew(c)).
Mat3 cayley(const Vec3& c);
/// Inverse Cayley: R -> c = tan(theta/2) * axis. Throws DegenerateInputError for a half turn
/// (theta = +-pi, where c is infinite) and for theta within 1e-6 rad of it.
Vec3 inverseCayley(const Mat3& R);

/// Unit quaternion -> rotation matrix. Throws InvalidInputError when |q| differs from 1 by more than 1e-6.
Mat3 matrixFromQuaternion(const Quat& q);
/// Rotation matrix -> unit quaternion with w >= 0 (q and -q are the same rotation).
Quat quaternionFromMatrix(const Mat3& R);
/// Quaternion from message storage order (x, y, z, w). Eigen's constructor takes (w, x, y, z): this is the
/// one place the order is swapped.
Quat quaternionFromXyzw(double x, double y, double z, double w);
/// Message storage order (x, y, z, w) of a quaternion.
Eigen::Vector4d quaternionToXyzw(const Quat& q);

/// Roll-pitch-yaw (rad) -> R = Rz(yaw) Ry(pitch) Rx(roll).
Mat3 matrixFromRpy(double roll, double pitch, double yaw);
/// R -> (roll, pitch, yaw) with pitch in [-pi/2, pi/2]. At pitch = +-pi/2 (gimbal lock) roll is set to 0
/// and yaw carries the whole remaining rotation, so matrixFromRpy of the result equals R.
Vec3 rpyFromMatrix(const Mat3& R);

/// Nearest rotation in the Frobenius norm (SVD projection U diag(1,1,det(UV^T)) V^T).
Mat3 orthonormalizeSvd(const Mat3& M);
/// The course notes' cross-product method: keep the direction of the first column, make the third the
/// cross product of the first two, then the second the cross product of the third and first.
Mat3 orthonormalizeCrossProduct(const Mat3& M);

/// Angle (rad, in [0, pi]) of the rotation that takes R1 to R2: |log(R1^T R2)|.
double rotationAngleBetween(const Mat3& R1, const Mat3& R2);

/// Throws InvalidInputError naming `what` unless R is finite, orthonormal and has det +1 within
/// kRotationTolerance.
void checkRotation(const Mat3& R, const std::string& what);
/// Throws InvalidInputError naming `what` unless every entry is finite.
void checkFinite(const Eigen::Ref<const Eigen::MatrixXd>& M, const std::string& what);

}  // namespace surgnav
