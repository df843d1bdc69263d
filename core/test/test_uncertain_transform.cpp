// Uncertain transforms: direction conventions, the message covariance convention on a hand-derived case,
// Monte Carlo agreement of first-order propagation (composition, inverse, tip point), confidence containment,
// exactness of the linearised worst case, and bad input.
#include <gtest/gtest.h>

#include <random>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"

using namespace surgnav;

namespace {

double relativeFrobenius(const Eigen::MatrixXd& estimate, const Eigen::MatrixXd& reference) {
  return (estimate - reference).norm() / reference.norm();
}

Mat3 randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Quat q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

// A random SPD covariance in the message convention with the given rotation/translation sigmas and
// correlations between every component.
Mat6 randomMessageCovariance(std::mt19937& rng, double sigma_trans, double sigma_rot) {
  std::normal_distribution<double> n(0.0, 1.0);
  Mat6 L = Mat6::Zero();
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j <= i; ++j) L(i, j) = (i == j) ? 1.0 : 0.4 * n(rng);
  Mat6 C = L * L.transpose();
  const Eigen::Matrix<double, 6, 1> d = C.diagonal().cwiseSqrt().cwiseInverse();
  C = d.asDiagonal() * C * d.asDiagonal();  // correlation matrix
  Vec6 s;
  s << sigma_trans, sigma_trans, sigma_trans, sigma_rot, sigma_rot, sigma_rot;
  return s.asDiagonal() * C * s.asDiagonal();
}

struct Edge {
  Mat3 R;
  Vec3 t;
  Mat6 cov_message;
  Eigen::LLT<Mat6> chol;
  bool inverted;  // the chain uses this edge's inverse
};

// Perturbs an edge in the message convention: t* = t + dt, R* = Exp(dtheta) R.
void perturbEdge(const Edge& e, const Vec6& m, Mat3* R, Vec3* t) {
  *R = expSO3(m.tail<3>()) * e.R;
  *t = e.t + m.head<3>();
}

// Composes the chain (with the inverses it uses) from perturbed edges.
void composeChain(const std::vector<Edge>& edges, const std::vector<Vec6>& m, Mat3* R_out, Vec3* t_out) {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
  for (size_t i = 0; i < edges.size(); ++i) {
    Mat3 Ri;
    Vec3 ti;
    perturbEdge(edges[i], m[i], &Ri, &ti);
    if (edges[i].inverted) {
      ti = -Ri.transpose() * ti;
      Ri.transposeInPlace();
    }
    t = R * ti + t;
    R = R * Ri;
  }
  *R_out = R;
  *t_out = t;
}

std::vector<Edge> randomChain(std::mt19937& rng, int n_edges) {
  std::uniform_real_distribution<double> lever(-0.3, 0.3), log_u(0.0, 1.0);
  std::vector<Edge> edges;
  for (int i = 0; i < n_edges; ++i) {
    Edge e;
    e.R = randomRotation(rng);
    e.t = Vec3(lever(rng), lever(rng), lever(rng));
    const double sigma_rot = 1e-4 * std::pow(100.0, log_u(rng));   // 1e-4 ... 1e-2 rad
    const double sigma_trans = 1e-4 * std::pow(10.0, log_u(rng));  // 1e-4 ... 1e-3 m
    e.cov_message = randomMessageCovariance(rng, sigma_trans, sigma_rot);
    e.chol.compute(e.cov_message);
    e.inverted = (i % 2 == 1);
    edges.push_back(e);
  }
  return edges;
}

UncertainTransform predictedChain(const std::vector<Edge>& edges) {
  UncertainTransform T;
  for (const Edge& e : edges) {
    const UncertainTransform Ti = UncertainTransform::fromMessage(e.R, e.t, e.cov_message);
    T = T * (e.inverted ? Ti.inverse() : Ti);
  }
  return T;
}

}  // namespace

TEST(TransformConvention, CompositionCancelsInnerNames) {
  // T_a_b: b's origin at (1, 0, 0) in a, same orientation. T_b_c: c rotated +90 deg about z in b.
  const UncertainTransform T_a_b(Mat3::Identity(), Vec3(1, 0, 0));
  const UncertainTransform T_b_c(rodrigues(Vec3::UnitZ(), M_PI / 2), Vec3::Zero());
  const UncertainTransform T_a_c = T_a_b * T_b_c;
  // The x axis of c is b's y axis; the point (1, 0, 0)_c is (0, 1, 0)_b and (1, 1, 0)_a.
  EXPECT_LE((T_a_c.transformPoint(Vec3(1, 0, 0)) - Vec3(1, 1, 0)).norm(), 1e-15);
  EXPECT_LE((T_a_c.translation() - Vec3(1, 0, 0)).norm(), 1e-15);  // pose of c in a
  const UncertainTransform T_c_a = T_a_c.inverse();
  EXPECT_LE((T_c_a.transformPoint(Vec3(1, 1, 0)) - Vec3(1, 0, 0)).norm(), 1e-15);
  const UncertainTransform T_b_c_again = between(T_a_b, T_a_c);
  EXPECT_LE((T_b_c_again.rotation() - T_b_c.rotation()).norm(), 1e-15);
}

TEST(TransformConvention, MessageCovarianceOnAHandDerivedCase) {
  // Parent a, child b rotated +90 deg about z: b's x axis is a's y axis, b's z is a's z.
  const Mat3 R = rodrigues(Vec3::UnitZ(), M_PI / 2);
  // Internal: variance 4e-6 m^2 along the child's x (eps_x), 1e-4 rad^2 about the child's z (alpha_z),
  // 9e-6 about the child's x (alpha_x), correlation 1e-5 between eps_x and alpha_x.
  Mat6 internal = Mat6::Zero();
  internal(3, 3) = 4e-6;   // eps_x
  internal(2, 2) = 1e-4;   // alpha_z
  internal(0, 0) = 9e-6;   // alpha_x
  internal(0, 3) = internal(3, 0) = 1e-6;
  // By hand: dt = R eps -> child x is parent y: message index 1 (dy). dtheta = R alpha: child x -> parent y:
  // index 4 (dry); child z -> parent z: index 5 (drz). The correlation lands at (1, 4).
  Mat6 expected = Mat6::Zero();
  expected(1, 1) = 4e-6;
  expected(5, 5) = 1e-4;
  expected(4, 4) = 9e-6;
  expected(1, 4) = expected(4, 1) = 1e-6;
  EXPECT_LE((toMessageCovariance(R, internal) - expected).cwiseAbs().maxCoeff(), 1e-20);
  EXPECT_LE((fromMessageCovariance(R, expected) - internal).cwiseAbs().maxCoeff(), 1e-20);
  const UncertainTransform T = UncertainTransform::fromMessage(R, Vec3(0.1, 0.2, 0.3), expected);
  EXPECT_LE((T.covariance() - internal).cwiseAbs().maxCoeff(), 1e-20);
  EXPECT_LE((T.messageCovariance() - expected).cwiseAbs().maxCoeff(), 1e-20);
  // Orientation covariance is the dtheta block of the message covariance.
  EXPECT_LE((T.orientationCovariance() - expected.bottomRightCorner<3, 3>()).cwiseAbs().maxCoeff(), 1e-20);
}

TEST(TransformConvention, AdjointConjugatesTheExponential) {
  std::mt19937 rng(21);
  const Mat3 R = randomRotation(rng);
  const Vec3 t(0.1, -0.2, 0.05);
  const Vec3 a(1e-6, -2e-6, 5e-7), e(1e-7, 3e-7, -2e-7);  // small: the check is first order
  // T Exp(eta) T^-1 = Exp(Ad eta), checked to first order on the translation and exactly on rotation.
  Vec6 eta;
  eta << a, e;
  const Vec6 ad = adjoint(R, t) * eta;
  const Mat3 lhs_R = R * expSO3(a) * R.transpose();
  EXPECT_LE((lhs_R - expSO3(ad.head<3>())).norm(), 1e-15);
  const Vec3 lhs_t = R * e + t - lhs_R * t;  // translation of T dT T^-1 with dT = [Exp(a), e]
  EXPECT_LE((lhs_t - ad.tail<3>()).norm(), 1e-5 * ad.tail<3>().norm());
}

TEST(TransformMonteCarlo, ChainInverseAndTipCovarianceAgreeWithSampling) {
  std::mt19937 rng(2024);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> lever(-0.3, 0.3);
  const int kSamples = 100000;
  const double kChi2_95 = chi2inv3(0.95);
  for (int trial = 0; trial < 8; ++trial) {
    const int n_edges = 2 + trial % 4;  // 2 ... 5 edges
    const std::vector<Edge> edges = randomChain(rng, n_edges);
    const UncertainTransform T = predictedChain(edges);
    const UncertainTransform Tinv = T.inverse();
    const Vec3 q(lever(rng), lever(rng), lever(rng));
    const PointErrorReport tip = pointErrorReport(T, q, 0.95);
    const Mat3 tip_info = tip.point.covariance.inverse();

    Mat6 S = Mat6::Zero(), Sinv = Mat6::Zero();
    Mat3 Sx = Mat3::Zero();
    int inside_ellipsoid = 0, inside_sphere = 0;
    std::vector<Vec6> m(edges.size());
    for (int s = 0; s < kSamples; ++s) {
      for (size_t i = 0; i < edges.size(); ++i) {
        Vec6 z;
        for (int k = 0; k < 6; ++k) z[k] = n01(rng);
        m[i] = edges[i].chol.matrixL() * z;
      }
      Mat3 R;
      Vec3 t;
      composeChain(edges, m, &R, &t);
      // Right perturbation of the composition: T^-1 T* = [R^T R*, R^T (t* - t)].
      Vec6 eta;
      eta << logSO3(orthonormalizeSvd(T.rotation().transpose() * R)), T.rotation().transpose() * (t - T.translation());
      S += eta * eta.transpose();
      // Right perturbation of the inverse: T_inv^-1 T_inv* = T T*^-1.
      const Mat3 Ri = R.transpose();
      const Vec3 ti = -Ri * t;
      Vec6 eta_inv;
      eta_inv << logSO3(orthonormalizeSvd(Tinv.rotation().transpose() * Ri)),
          Tinv.rotation().transpose() * (ti - Tinv.translation());
      Sinv += eta_inv * eta_inv.transpose();
      const Vec3 dx = R * q + t - tip.point.position;
      Sx += dx * dx.transpose();
      if (dx.dot(tip_info * dx) <= kChi2_95) ++inside_ellipsoid;
      if (dx.norm() <= tip.position.bound) ++inside_sphere;
    }
    S /= kSamples;
    Sinv /= kSamples;
    Sx /= kSamples;
    SCOPED_TRACE("trial " + std::to_string(trial) + ", " + std::to_string(n_edges) + " edges");
    EXPECT_LT(relativeFrobenius(T.covariance(), S), 0.03);
    EXPECT_LT(relativeFrobenius(Tinv.covariance(), Sinv), 0.03);
    EXPECT_LT(relativeFrobenius(tip.point.covariance, Sx), 0.03);
    const double f_ellipsoid = double(inside_ellipsoid) / kSamples;
    EXPECT_GE(f_ellipsoid, 0.94);
    EXPECT_LE(f_ellipsoid, 0.96);
    EXPECT_GE(double(inside_sphere) / kSamples, 0.95);
    EXPECT_NEAR(tip.position.rms, std::sqrt(Sx.trace()), 0.03 * tip.position.rms);
  }
}

TEST(TransformWorstCase, LinearisedBoundIsExactAndAttainedAtABoxVertex) {
  std::mt19937 rng(77);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 6; ++trial) {
    const std::vector<Edge> edges = randomChain(rng, 2 + trial % 4);
    // Half the edges carry explicit bounds, the others take 3 sigma of their covariance diagonal.
    std::vector<Vec6> bounds;
    UncertainTransform T;
    for (size_t i = 0; i < edges.size(); ++i) {
      const Edge& e = edges[i];
      Vec6 b = 3.0 * e.cov_message.diagonal().cwiseSqrt();
      std::optional<Vec6> explicit_b;
      if (i % 2 == 0) {
        b = b.cwiseProduct(Vec6::Constant(0.5) + 0.4 * Vec6::Random());
        explicit_b = b;
      }
      bounds.push_back(b);
      const UncertainTransform Ti = UncertainTransform::fromMessage(e.R, e.t, e.cov_message, explicit_b);
      T = T * (e.inverted ? Ti.inverse() : Ti);
    }
    const Vec3 q(0.1, -0.2, 0.25);
    const PointErrorReport report = pointErrorReport(T, q);

    // Independent Jacobian of the tip position with respect to every edge's message error, by central
    // differences of the exact composition.
    const size_t n = edges.size();
    Eigen::MatrixXd J(3, 6 * n);
    std::vector<Vec6> m(n, Vec6::Zero());
    for (size_t i = 0; i < n; ++i) {
      for (int k = 0; k < 6; ++k) {
        const double h = 1e-6;
        Mat3 Rp, Rm;
        Vec3 tp, tm;
        m[i][k] = h;
        composeChain(edges, m, &Rp, &tp);
        m[i][k] = -h;
        composeChain(edges, m, &Rm, &tm);
        m[i][k] = 0.0;
        J.col(6 * i + k) = ((Rp * q + tp) - (Rm * q + tm)) / (2 * h);
      }
    }
    Eigen::VectorXd b_all(6 * n);
    for (size_t i = 0; i < n; ++i) b_all.segment<6>(6 * i) = bounds[i];
    const Vec3 c = J.cwiseAbs() * b_all;
    EXPECT_LE((c - report.point.worst_case_axes).norm(), 1e-6 * c.norm());
    EXPECT_NEAR(report.position.worst_case, c.norm(), 1e-6 * c.norm());

    // No linearised sample in the box exceeds it; the vertex sign(J_j) attains axis j.
    for (int s = 0; s < 20000; ++s) {
      Eigen::VectorXd e(6 * n);
      for (int k = 0; k < e.size(); ++k) e[k] = u(rng) * b_all[k];
      if (s % 2) e = e.cwiseSign().cwiseProduct(b_all);  // a random vertex
      const Vec3 dx = J * e;
      EXPECT_LE(dx.norm(), report.position.worst_case * (1 + 1e-9));
      for (int j = 0; j < 3; ++j) EXPECT_LE(std::abs(dx[j]), c[j] * (1 + 1e-9));
    }
    for (int j = 0; j < 3; ++j) {
      const Eigen::VectorXd vertex = J.row(j).transpose().cwiseSign().cwiseProduct(b_all);
      EXPECT_NEAR((J * vertex)[j], c[j], 1e-12 + 1e-9 * c[j]);
    }
  }
}

TEST(TransformBadInput, RefusedWithANamedField) {
  const Mat3 R = Mat3::Identity();
  Mat6 cov = 1e-6 * Mat6::Identity();
  auto expectMessage = [](auto&& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no exception, expected one naming " << needle;
    } catch (const InvalidInputError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expectMessage([&] { UncertainTransform::fromMessage(R, Vec3(std::nan(""), 0, 0), cov); }, "translation");
  expectMessage([&] { UncertainTransform::fromMessage(1.1 * R, Vec3::Zero(), cov); }, "rotation");
  Mat6 asym = cov;
  asym(0, 1) = 1e-7;
  expectMessage([&] { UncertainTransform::fromMessage(R, Vec3::Zero(), asym); }, "not symmetric");
  Mat6 neg = cov;
  neg(2, 2) = -1e-6;
  expectMessage([&] { UncertainTransform::fromMessage(R, Vec3::Zero(), neg); }, "positive semi-definite");
  Mat6 inf = cov;
  inf(5, 5) = std::numeric_limits<double>::infinity();
  expectMessage([&] { UncertainTransform::fromMessage(R, Vec3::Zero(), inf); }, "covariance");
  Vec6 b = -Vec6::Ones();
  expectMessage([&] { UncertainTransform::fromMessage(R, Vec3::Zero(), cov, b); }, "bounds");
  expectMessage([&] { UncertainTransform(R, Vec3(0, std::numeric_limits<double>::infinity(), 0)); }, "translation");
}

TEST(TransformErrorSources, ExplicitSourcesReproduceTheEdgeSourceAndCarryAScalarExactly) {
  std::mt19937 rng(31);
  const Mat3 R = randomRotation(rng);
  const Vec3 t(0.2, -0.1, 0.3);
  const Mat6 C = randomMessageCovariance(rng, 3e-4, 2e-3);
  const Vec6 b = 3.0 * C.diagonal().cwiseSqrt();
  const UncertainTransform T_before(randomRotation(rng), Vec3(0.5, 0.1, -0.2));
  const UncertainTransform T_after =
      UncertainTransform::fromMessage(randomRotation(rng), Vec3(-0.1, 0.4, 0.2), randomMessageCovariance(rng, 1e-4, 1e-3));

  // The edge's own source written out, J = P^-1 (M = R^T, u = 0): the same transform as fromMessage.
  ErrorSourceList edge;
  edge.push_back(ErrorSource{R.transpose(), Vec3::Zero(), b});
  const UncertainTransform A = UncertainTransform::fromMessage(R, t, C);
  const UncertainTransform B = UncertainTransform::fromInternalWithSources(R, t, fromMessageCovariance(R, C), edge);
  const Vec3 q(0.1, 0.05, -0.2);
  const PointErrorReport ra = pointErrorReport(T_before * A * T_after, q);
  const PointErrorReport rb = pointErrorReport(T_before * B * T_after, q);
  EXPECT_LE((ra.point.covariance - rb.point.covariance).norm(), 1e-15 * ra.point.covariance.norm());
  EXPECT_LE((ra.point.worst_case_axes - rb.point.worst_case_axes).norm(), 1e-15 * ra.point.worst_case_axes.norm());
  EXPECT_EQ(B.errorSources().size(), 1u);

  // A scalar rotation error d about the unit axis a at the identity: eta = [a d; 0], |d| <= 2e-3. Source
  // M = [a, y, a x y] with the bound on dtheta_x only. The worst case of a point x = T_before E q equals
  // |dx/dd| b = |R_before (a x q)| b per axis, exactly; a box over the three components of a d would be larger.
  const Vec3 a = Vec3(0.3, -0.5, 0.8).normalized();
  const Vec3 y = a.unitOrthogonal();
  Mat3 M;
  M << a, y, a.cross(y);
  const double sigma = 2e-3 / 3.0;
  Mat6 cov = Mat6::Zero();
  cov.topLeftCorner<3, 3>() = sigma * sigma * a * a.transpose();
  ErrorSourceList scalar;
  Vec6 bound = Vec6::Zero();
  bound[3] = 2e-3;
  scalar.push_back(ErrorSource{M, Vec3::Zero(), bound});
  const UncertainTransform E = UncertainTransform::fromInternalWithSources(Mat3::Identity(), Vec3::Zero(), cov, scalar);
  const PointErrorReport r = pointErrorReport(T_before * E, q);
  const Vec3 expected = (T_before.rotation() * a.cross(q)).cwiseAbs() * 2e-3;
  EXPECT_LE((r.point.worst_case_axes - expected).norm(), 1e-15);
  const Vec3 sensitivity = T_before.rotation() * a.cross(q);
  EXPECT_LE((r.point.covariance - sigma * sigma * sensitivity * sensitivity.transpose()).norm(), 1e-18);
  const Vec3 box = (T_before.rotation() * skew(q)).cwiseAbs() * (a.cwiseAbs() * 2e-3);
  EXPECT_GT(box.norm(), 1.2 * expected.norm());

  // Bad sources are refused by name.
  auto expectMessage = [](auto&& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no exception, expected one naming " << needle;
    } catch (const InvalidInputError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  ErrorSourceList bad = scalar;
  bad[0].bound[3] = -1.0;
  expectMessage([&] { UncertainTransform::fromInternalWithSources(Mat3::Identity(), Vec3::Zero(), cov, bad); },
                "error source 0 bound");
  bad = scalar;
  bad[0].M(1, 1) = std::nan("");
  expectMessage([&] { UncertainTransform::fromInternalWithSources(Mat3::Identity(), Vec3::Zero(), cov, bad); },
                "error source 0 M");
  expectMessage([&] { UncertainTransform::fromInternalWithSources(Mat3::Identity(), Vec3::Zero(), -cov, scalar); },
                "covariance");
}
