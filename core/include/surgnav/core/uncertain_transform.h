// A rigid transform T_a_b with first-order uncertainty, and its propagation through chains.
//
// T_a_b maps coordinates in frame b to frame a: p_a = R p_b + t (doc/conventions.md section 2).
//
// Internal error model (the course notes' right perturbation): the true transform is T* = T * dT(eta),
// dT = [Exp(alpha), eps], eta = [alpha; eps] (rotation first), expressed in the CHILD frame b.
// covariance() is the 6x6 covariance of eta.
//
// Public (message) convention, doc/conventions.md section 3: m = [dt; dtheta] with t* = t + dt,
// R* = Exp(dtheta) R, expressed in the PARENT frame a, ROS PoseWithCovariance order. The two are related by
// dt = R eps, dtheta = R alpha; toMessageCovariance()/fromMessageCovariance() are the one place that converts.
//
// Worst-case bounds (doc/conventions.md section 4): every edge that enters a chain is an error source whose
// components in the message convention are bounded, |m_i| <= b_i. A composed transform keeps, per source,
// the Jacobian from that source's m to its own eta, so the linearised worst case at any point of the chain
// is exact (sum of |J| b over every component of every edge), not a box of boxes.
//
// Edges are treated as independent (the default model of the conventions).
#pragma once

#include <algorithm>
#include <cstddef>
#include <optional>
#include <vector>

#include "surgnav/core/types.h"

namespace surgnav {

/// Default multiplier k in b_i = k sigma_i for an edge given without explicit worst-case bounds.
constexpr double kDefaultBoundSigmas = 3.0;

/// One bounded error source of a transform: eta = sum over sources of J * m_source, |m_source_i| <= bound_i.
///
/// J = d(eta of this transform) / d(m of the source edge), m in the source's message convention, always has the
/// block form J = [0  M; M  skew(u) M] (rows eta = [alpha; eps], columns m = [dt; dtheta]): an edge's own source
/// is P^-1 = [0 R^T; R^T 0] (M = R^T, u = 0), and the adjoint of any transform maps that form onto itself
/// (Ad(R, t) J has M' = R M, u' = R u + t; an inverse negates M). So a source is stored as (M, u): 12 numbers
/// instead of 36, and propagating it through a composition costs a 3x3 product instead of a 6x6 one.
struct ErrorSource {
  Mat3 M;      ///< the dtheta -> alpha and dt -> eps block of J
  Vec3 u;      ///< the lever of the dtheta -> eps block, skew(u) M
  Vec6 bound;  ///< per-component bound on the source's m = [dt (m); dtheta (rad)].

  /// The full 6x6 Jacobian J = [0 M; M skew(u) M].
  Mat6 jacobian() const;
};

/// The error sources of a transform: a vector with room for kInline sources in place (no heap allocation
/// for chains of up to kInline bounded edges; longer chains spill to the heap).
class ErrorSourceList {
 public:
  static constexpr std::size_t kInline = 8;
  using value_type = ErrorSource;
  using const_iterator = const ErrorSource*;
  using iterator = ErrorSource*;

  ErrorSourceList() = default;
  ErrorSourceList(const ErrorSourceList& other) { assign(other); }
  ErrorSourceList& operator=(const ErrorSourceList& other) {
    if (this != &other) assign(other);
    return *this;
  }
  ErrorSourceList(ErrorSourceList&& other) noexcept { take(other); }
  ErrorSourceList& operator=(ErrorSourceList&& other) noexcept {
    if (this != &other) take(other);
    return *this;
  }

  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  const ErrorSource* data() const { return size_ <= kInline ? inline_ : heap_.data(); }
  ErrorSource* data() { return size_ <= kInline ? inline_ : heap_.data(); }
  const ErrorSource* begin() const { return data(); }
  const ErrorSource* end() const { return data() + size_; }
  ErrorSource* begin() { return data(); }
  ErrorSource* end() { return data() + size_; }
  const ErrorSource& operator[](std::size_t i) const { return data()[i]; }
  ErrorSource& operator[](std::size_t i) { return data()[i]; }
  const ErrorSource& front() const { return data()[0]; }
  const ErrorSource& back() const { return data()[size_ - 1]; }

  void clear() {
    size_ = 0;
    heap_.clear();
  }
  /// Makes the list n long (new entries uninitialised) and returns its storage.
  ErrorSource* resize(std::size_t n) {
    if (n > kInline) {
      if (size_ <= kInline) heap_.assign(inline_, inline_ + size_);
      heap_.resize(n);
    } else if (size_ > kInline) {
      std::copy(heap_.begin(), heap_.begin() + n, inline_);
      heap_.clear();
    }
    size_ = n;
    return data();
  }
  void push_back(const ErrorSource& s) {
    const std::size_t n = size_;
    resize(n + 1)[n] = s;
  }
  /// Appends other's sources.
  void append(const ErrorSourceList& other) {
    const std::size_t n = size_;
    ErrorSource* d = resize(n + other.size_);
    std::copy(other.begin(), other.end(), d + n);
  }
  /// Conversion for code written against the former std::vector interface.
  std::vector<ErrorSource> toVector() const { return std::vector<ErrorSource>(begin(), end()); }

 private:
  void assign(const ErrorSourceList& other) {
    if (other.size_ <= kInline) {
      heap_.clear();
      std::copy(other.inline_, other.inline_ + other.size_, inline_);
    } else {
      heap_ = other.heap_;
    }
    size_ = other.size_;
  }
  void take(ErrorSourceList& other) {
    if (other.size_ <= kInline) {
      heap_.clear();
      std::copy(other.inline_, other.inline_ + other.size_, inline_);
    } else {
      heap_ = std::move(other.heap_);
    }
    size_ = other.size_;
    other.size_ = 0;
    other.heap_.clear();
  }

  std::size_t size_ = 0;
  ErrorSource inline_[kInline];
  std::vector<ErrorSource> heap_;  // all sources when size_ > kInline
};

/// A point in some frame with its 3x3 covariance (m^2) and the linearised map from every error source.
struct UncertainPoint {
  Vec3 position = Vec3::Zero();         ///< m
  Mat3 covariance = Mat3::Zero();       ///< m^2
  Vec3 worst_case_axes = Vec3::Zero();  ///< per-axis linearised worst case c_j = sum_i |J_ji| b_i (m)
};

class UncertainTransform {
 public:
  /// The identity, exact.
  UncertainTransform();

  /// An exact transform (no error sources). Validates R (orthonormal) and t (finite).
  UncertainTransform(const Mat3& R, const Vec3& t);

  /// A measured edge with its covariance in the PUBLIC (message) convention, [dt; dtheta] in the parent
  /// frame, m^2 / rad^2, and optional per-component worst-case bounds in the same convention (m, rad). Without
  /// bounds, b_i = bound_sigmas * sqrt(cov_message(i, i)). Validates everything (InvalidInputError names the
  /// field: rotation, translation, covariance, bounds).
  static UncertainTransform fromMessage(const Mat3& R, const Vec3& t, const Mat6& cov_message,
                                        const std::optional<Vec6>& bounds = std::nullopt,
                                        double bound_sigmas = kDefaultBoundSigmas);

  /// As fromMessage without validating R, t, the covariance or the bounds: for inputs the caller has already
  /// checked (the frame graph builds interpolated tracker samples from validated ones on its hot path).
  /// Passing invalid data here is a programming error; use fromMessage for anything from outside.
  static UncertainTransform fromMessageUnchecked(const Mat3& R, const Vec3& t, const Mat6& cov_message,
                                                 const std::optional<Vec6>& bounds = std::nullopt,
                                                 double bound_sigmas = kDefaultBoundSigmas);

  /// As fromMessage, with the covariance of the INTERNAL right perturbation eta = [alpha; eps] (child frame).
  static UncertainTransform fromInternal(const Mat3& R, const Vec3& t, const Mat6& cov_internal,
                                         const std::optional<Vec6>& bounds_message = std::nullopt,
                                         double bound_sigmas = kDefaultBoundSigmas);

  /// A transform whose error is given as explicit worst-case sources rather than as one box in its own message
  /// convention: eta = sum_s J_s m_s with J_s = [0 M_s; M_s skew(u_s) M_s] and |m_s,i| <= bound_s,i (see
  /// ErrorSource). For an error that is not a box of [dt; dtheta], e.g. a joint reading, a single scalar about or
  /// along the joint axis a: M_s a rotation with M_s e_x = a, u_s = 0 and the bound on dtheta_x (revolute) or
  /// dt_x (prismatic) only, which makes the chain's linearised worst case sum |J| b exact.
  /// cov_internal is the covariance of eta = [alpha; eps] (rad^2, m^2, child frame); the caller keeps it
  /// consistent with the sources (sum_s J_s Sigma_m,s J_s^T; not checked). Validates R, t, the covariance and
  /// every source (finite M, u and bounds, bounds >= 0): InvalidInputError naming the field.
  static UncertainTransform fromInternalWithSources(const Mat3& R, const Vec3& t, const Mat6& cov_internal,
                                                    ErrorSourceList sources);

  const Mat3& rotation() const { return R_; }
  const Vec3& translation() const { return t_; }
  /// The transform without its error model.
  RigidPose pose() const { return RigidPose{R_, t_}; }
  /// Covariance of the internal right perturbation eta = [alpha; eps] (rad^2, m^2, child frame).
  const Mat6& covariance() const { return cov_; }
  /// Covariance in the public message convention: [dt; dtheta] in the parent frame.
  Mat6 messageCovariance() const;
  const ErrorSourceList& errorSources() const { return sources_; }

  /// T_a_c = T_a_b * T_b_c: Sigma_ac = Ad(T_bc^-1) Sigma_ab Ad(T_bc^-1)^T + Sigma_bc.
  UncertainTransform operator*(const UncertainTransform& T_b_c) const;
  /// T_b_a = T_a_b^-1 = [R^T, -R^T t]: Sigma_ba = Ad(T_ab) Sigma_ab Ad(T_ab)^T.
  UncertainTransform inverse() const;
  /// T_a_b^-1 * T_a_c in one step (one covariance propagation instead of two): see between().
  UncertainTransform inverseTimes(const UncertainTransform& T_a_c) const;

  /// p_a = T_a_b * q_b for an exact point q_b (m).
  Vec3 transformPoint(const Vec3& q_b) const { return R_ * q_b + t_; }
  /// The point q_b with its covariance Sigma_q (in frame b) mapped into frame a with the lever-arm term:
  /// Sigma_x = R (skew(q) S_aa skew(q)^T - skew(q) S_ae - S_ea skew(q)^T + S_ee) R^T + R Sigma_q R^T.
  UncertainPoint transformPoint(const Vec3& q_b, const Mat3& Sigma_q_b) const;
  /// Jacobian of the point x_a = T_a_b * q_b with respect to eta: R [-skew(q), I].
  Mat36 pointJacobian(const Vec3& q_b) const;

  /// Orientation error of T in the parent frame: covariance of dtheta (rad^2) and per-axis worst case (rad).
  Mat3 orientationCovariance() const;
  Vec3 orientationWorstCaseAxes() const;

 private:
  struct Uninitialized {};
  explicit UncertainTransform(Uninitialized) {}

  Mat3 R_;
  Vec3 t_;
  Mat6 cov_;
  ErrorSourceList sources_;
};

/// T_a_b = T_w_a^-1 * T_w_b: the pose of b in a, given both in a common frame w. Computed in one step:
/// eta_ab = -Ad(T_ab^-1) eta_wa + eta_wb (the same result as T_w_a.inverse() * T_w_b, one propagation fewer).
UncertainTransform between(const UncertainTransform& T_w_a, const UncertainTransform& T_w_b);

/// SE(3) adjoint for the [rotation; translation] ordering: Ad(T) = [R 0; skew(t) R  R],
/// so that T Exp(eta) T^-1 = Exp(Ad(T) eta).
Mat6 adjoint(const Mat3& R, const Vec3& t);

/// The one conversion between the internal right perturbation (eta = [alpha; eps], child frame) and the
/// public message convention (m = [dt; dtheta], parent frame): m = P(R) eta with P = [0 R; R 0].
Mat6 messageFromInternalJacobian(const Mat3& R);
Mat6 toMessageCovariance(const Mat3& R, const Mat6& cov_internal);
Mat6 fromMessageCovariance(const Mat3& R, const Mat6& cov_message);

/// Throws InvalidInputError naming `what` unless C is finite, symmetric (relative 1e-9) and positive
/// semi-definite (smallest eigenvalue >= -1e-12 * largest).
void checkCovariance(const Eigen::Ref<const Eigen::MatrixXd>& C, const std::string& what);

}  // namespace surgnav
