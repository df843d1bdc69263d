// Bounded-error frame analysis: analytic cases and brute force over the vertices of the error box, with the
// real (nonlinear) SVD fit at every vertex.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "surgnav/core/bounded_error.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {

struct Outputs {
  Vec3 dtheta, dt, dtip;  // tracker frame
  Vec6 eta;               // T_est = T_true dT(eta)
};

// Refit by SVD with the box vertex applied: v_k + dv_k against b_k + db_k.
Outputs refit(const std::vector<Vec3>& b_true, const Mat3& R, const Vec3& t, const std::vector<Vec3>& dv,
              const std::vector<Vec3>& db, const Vec3& tip) {
  RegistrationProblem P;
  for (std::size_t k = 0; k < b_true.size(); ++k) {
    P.moving_points.push_back(b_true[k] + db[k]);
    P.fixed_points.push_back(R * b_true[k] + t + dv[k]);
  }
  P.fle_rms = 0.0;
  const RegistrationResult r = registerPoints(P);
  const Mat3& Re = r.T_fixed_moving.rotation();
  const Vec3& te = r.T_fixed_moving.translation();
  Outputs o;
  o.dtheta = logSO3(Re * R.transpose());
  o.dt = te - t;
  o.dtip = (Re * tip + te) - (R * tip + t);
  o.eta << logSO3(R.transpose() * Re), R.transpose() * (te - t);
  return o;
}

std::vector<Vec3> unpack(unsigned long long mask, int first_bit, int n, double bound) {
  std::vector<Vec3> d(n);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < 3; ++j) d[k](j) = ((mask >> (first_bit + 3 * k + j)) & 1ULL) ? bound : -bound;
  return d;
}

}  // namespace

TEST(BoundedError, AnalyticCentredSquare) {
  // Centred square of half-side a, R = I: translation decouples, dt = mean dv -> eps per axis; rotation about
  // z: alpha_z = sum (b x dv)_z / (8 a^2) -> worst eps / a.
  const double a = 0.04, eps = 0.2e-3, beta = 0.05e-3;
  const std::vector<Vec3> b = {Vec3(a, a, 0), Vec3(-a, a, 0), Vec3(-a, -a, 0), Vec3(a, -a, 0)};
  const BoundedErrorResult r = boundedErrorAnalysis(b, b, eps);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(r.translation.axes(j), eps, 1e-15);
  EXPECT_NEAR(r.rotation.axes(2), eps / a, 1e-12);
  EXPECT_NEAR(r.translation.norm, std::sqrt(3.0) * eps, 1e-15);
  // With model errors and a rotated frame: dt = -R mean db -> axis i: eps + beta sum_j |R_ij|.
  const Mat3 R = rodrigues(Vec3(0.2, 1, -0.4), 0.8);
  const Vec3 t(0.1, 0.2, -1.0);
  std::vector<Vec3> v;
  for (const Vec3& p : b) v.push_back(R * p + t);
  const BoundedErrorResult rb = boundedErrorAnalysis(b, v, eps, beta, {Vec3::Zero()});
  for (int i = 0; i < 3; ++i) {
    // dt = (1/N) sum (dv_k - R db_k): the dv part is R (1/N) sum R^T dv_k = (1/N) sum dv_k.
    EXPECT_NEAR(rb.translation.axes(i), eps + beta * R.row(i).cwiseAbs().sum(), 1e-15);
  }
  // The tip at the body origin (the centroid) has the translation's bound.
  EXPECT_LT((rb.tips[0].axes - rb.translation.axes).norm(), 1e-15);
  EXPECT_LT((rb.tips_tracker[0] - t).norm(), 1e-12);
  EXPECT_LT((rb.message_bounds.head<3>() - rb.translation.axes).norm(), 1e-18);
  EXPECT_LT((rb.message_bounds.tail<3>() - rb.rotation.axes).norm(), 1e-18);
}

TEST(BoundedError, BruteForceOverBoxVerticesMarkersOnly) {
  // Four markers (2^12 vertices): the linearised bound equals the max over vertices of S z exactly, and the
  // real SVD refit at each vertex agrees to second order.
  const std::vector<Vec3> b = {Vec3(0, 0, 0), Vec3(0, 0.05, 0), Vec3(0.03, 0.085, 0), Vec3(-0.035, 0.11, 0.01)};
  const Mat3 R = rodrigues(Vec3(1, -2, 0.5), 1.3);
  const Vec3 t(0.05, -0.1, -1.1);
  const Vec3 tip(0, -0.16, 0);
  const double eps = 0.25e-3;
  std::vector<Vec3> v;
  for (const Vec3& p : b) v.push_back(R * p + t);
  const BoundedErrorResult r = boundedErrorAnalysis(b, v, eps, 0.0, {tip});
  const int n = 4;
  Vec3 lin_rot = Vec3::Zero(), lin_tr = Vec3::Zero(), lin_tip = Vec3::Zero();
  Vec3 nl_rot = Vec3::Zero(), nl_tr = Vec3::Zero(), nl_tip = Vec3::Zero();
  double worst_eta_mismatch = 0.0;
  const std::vector<Vec3> zero(n, Vec3::Zero());
  for (unsigned long long m = 0; m < (1ULL << (3 * n)); ++m) {
    const std::vector<Vec3> dv = unpack(m, 0, n, eps);
    Eigen::VectorXd z(3 * n);
    for (int k = 0; k < n; ++k) z.segment<3>(3 * k) = dv[k];
    const Vec6 eta = r.sensitivity * z;
    lin_rot = lin_rot.cwiseMax((R * eta.head<3>()).cwiseAbs());
    lin_tr = lin_tr.cwiseMax((R * eta.tail<3>()).cwiseAbs());
    lin_tip = lin_tip.cwiseMax((R * (-skew(tip) * eta.head<3>() + eta.tail<3>())).cwiseAbs());
    const Outputs o = refit(b, R, t, dv, zero, tip);
    nl_rot = nl_rot.cwiseMax(o.dtheta.cwiseAbs());
    nl_tr = nl_tr.cwiseMax(o.dt.cwiseAbs());
    nl_tip = nl_tip.cwiseMax(o.dtip.cwiseAbs());
    worst_eta_mismatch = std::max(worst_eta_mismatch, (o.eta - eta).norm() / eta.norm());
  }
  std::printf("[ BOUND  ] rotation bound %.4f mrad (vertices: linear %.4f, SVD %.4f), tip bound %.4f mm "
              "(SVD %.4f), eta linear-vs-SVD worst %.2e\n",
              r.rotation.axes.maxCoeff() * 1e3, lin_rot.maxCoeff() * 1e3, nl_rot.maxCoeff() * 1e3,
              r.tips[0].axes.maxCoeff() * 1e3, nl_tip.maxCoeff() * 1e3, worst_eta_mismatch);
  for (int j = 0; j < 3; ++j) {
    // Exactness: the closed form is the vertex maximum of the linear map.
    EXPECT_NEAR(r.rotation.axes(j), lin_rot(j), 1e-12 * lin_rot(j));
    EXPECT_NEAR(r.translation.axes(j), lin_tr(j), 1e-12 * lin_tr(j));
    EXPECT_NEAR(r.tips[0].axes(j), lin_tip(j), 1e-12 * lin_tip(j));
    // The real fit: within 1 % (second-order terms).
    EXPECT_NEAR(nl_rot(j) / r.rotation.axes(j), 1.0, 0.01);
    EXPECT_NEAR(nl_tr(j) / r.translation.axes(j), 1.0, 0.01);
    EXPECT_NEAR(nl_tip(j) / r.tips[0].axes(j), 1.0, 0.01);
  }
  EXPECT_LT(worst_eta_mismatch, 0.02);
  // Norm figure is an upper bound on the largest vector error.
  EXPECT_GE(r.tips[0].norm, nl_tip.norm() * 0.99);
  // The per-component message bounds, fed to the frame graph's box model, are conservative at the tip.
  const UncertainTransform T = UncertainTransform::fromMessage(r.T_tracker_body.R, r.T_tracker_body.t, Mat6::Zero(), r.message_bounds);
  const UncertainPoint up = T.transformPoint(tip, Mat3::Zero());
  for (int j = 0; j < 3; ++j) EXPECT_GE(up.worst_case_axes(j), r.tips[0].axes(j) * (1 - 1e-12));
}

TEST(BoundedError, BruteForceOverBoxVerticesWithModelErrors) {
  // Three markers with model errors: 2^18 vertices of [dv; db], linear map (exact check), and the real fit
  // on every 16th vertex.
  const std::vector<Vec3> b = {Vec3(0.01, 0, 0), Vec3(0, 0.06, 0.005), Vec3(0.045, 0.09, -0.01)};
  const Mat3 R = rodrigues(Vec3(-1, 0.3, 2), 2.5);
  const Vec3 t(-0.2, 0.1, -0.9);
  const Vec3 tip(0.02, -0.14, 0.01);
  const double eps = 0.2e-3, beta = 0.05e-3;
  std::vector<Vec3> v;
  for (const Vec3& p : b) v.push_back(R * p + t);
  const BoundedErrorResult r = boundedErrorAnalysis(b, v, eps, beta, {tip});
  ASSERT_EQ(r.sensitivity.cols(), 18);
  const int n = 3;
  Vec3 lin_rot = Vec3::Zero(), lin_tip = Vec3::Zero(), nl_tip = Vec3::Zero();
  unsigned long long argmax[3] = {0, 0, 0};
  for (unsigned long long m = 0; m < (1ULL << 18); ++m) {
    const std::vector<Vec3> dv = unpack(m, 0, n, eps), db = unpack(m, 9, n, beta);
    Eigen::VectorXd z(18);
    for (int k = 0; k < n; ++k) z.segment<3>(3 * k) = dv[k], z.segment<3>(9 + 3 * k) = db[k];
    const Vec6 eta = r.sensitivity * z;
    lin_rot = lin_rot.cwiseMax((R * eta.head<3>()).cwiseAbs());
    const Vec3 dtip = (R * (-skew(tip) * eta.head<3>() + eta.tail<3>())).cwiseAbs();
    for (int j = 0; j < 3; ++j)
      if (dtip(j) > lin_tip(j)) lin_tip(j) = dtip(j), argmax[j] = m;
    if (m % 16 == 0) nl_tip = nl_tip.cwiseMax(refit(b, R, t, dv, db, tip).dtip.cwiseAbs());
  }
  for (int j = 0; j < 3; ++j) {
    EXPECT_NEAR(r.rotation.axes(j), lin_rot(j), 1e-12 * lin_rot(j));
    EXPECT_NEAR(r.tips[0].axes(j), lin_tip(j), 1e-12 * lin_tip(j));
    EXPECT_LT(nl_tip(j), r.tips[0].axes(j) * 1.01);  // sampled vertices (1 in 16) never beat the bound
    // The real fit at the worst vertex reaches the bound (to second order).
    const Outputs o = refit(b, R, t, unpack(argmax[j], 0, n, eps), unpack(argmax[j], 9, n, beta), tip);
    EXPECT_NEAR(std::abs(o.dtip(j)) / r.tips[0].axes(j), 1.0, 0.01) << "axis " << j;
  }
  // The model bound adds to the marker-only bound.
  const BoundedErrorResult r0 = boundedErrorAnalysis(b, v, eps, 0.0, {tip});
  EXPECT_TRUE((r.tips[0].axes.array() > r0.tips[0].axes.array()).all());
  EXPECT_THROW(boundedWorstCase(Eigen::Matrix<double, 3, 6>::Identity(), r0, eps, beta), InvalidInputError);
}

TEST(BoundedError, BadAndDegenerateInputsAreRefused) {
  const std::vector<Vec3> b = {Vec3(0, 0, 0), Vec3(0, 0.05, 0), Vec3(0.03, 0.085, 0)};
  EXPECT_THROW(boundedErrorAnalysis(b, b, -1e-3), InvalidInputError);
  EXPECT_THROW(boundedErrorAnalysis(b, b, 1e-3, std::nan("")), InvalidInputError);
  EXPECT_THROW(boundedErrorAnalysis(b, {b[0], b[1]}, 1e-3), InvalidInputError);
  EXPECT_THROW(boundedErrorAnalysis(b, b, 1e-3, 0.0, {Vec3(std::nan(""), 0, 0)}), InvalidInputError);
  const std::vector<Vec3> line = {Vec3(0, 0, 0), Vec3(0.05, 0, 0), Vec3(0.1, 0, 0)};
  EXPECT_THROW(boundedErrorAnalysis(line, line, 1e-3), DegenerateInputError);
  EXPECT_THROW(boundedErrorAnalysis({b[0], b[1]}, {b[0], b[1]}, 1e-3), DegenerateInputError);
}
