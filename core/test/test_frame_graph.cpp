// Frame graph: course-notes chains, uncertainty along chains (core composition and Monte Carlo),
// interpolation against analytic motion, latest common time, tree rules (status paths: test_frame_graph_status.cpp;
// clock rules: test_frame_graph_clock.cpp).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/rotation.h"

namespace surgnav {
namespace {

Mat3 randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return expSO3(Vec3(n(rng), n(rng), n(rng)));
}

Vec3 randomVec(std::mt19937& rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  return Vec3(u(rng), u(rng), u(rng));
}

/// A random SPD covariance in the message convention with translation sigmas ~ st (m), rotation ~ sr (rad).
Mat6 randomCovariance(std::mt19937& rng, double st, double sr) {
  std::normal_distribution<double> n(0.0, 1.0);
  Mat6 A;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) A(r, c) = n(rng) * (r < 3 ? st : sr) * 0.5;
  Mat6 S = A * A.transpose();
  for (int k = 0; k < 3; ++k) S(k, k) += st * st * 0.25;
  for (int k = 3; k < 6; ++k) S(k, k) += sr * sr * 0.25;
  return S;
}

Eigen::Isometry3d iso(const Mat3& R, const Vec3& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}

void expectTransformNear(const UncertainTransform& T, const Eigen::Isometry3d& expected, double tol) {
  EXPECT_LE((T.rotation() - expected.linear()).cwiseAbs().maxCoeff(), tol);
  EXPECT_LE((T.translation() - expected.translation()).cwiseAbs().maxCoeff(), tol);
}

void expectTransformNear(const UncertainTransform& T, const RigidPose& expected, double tol) {
  EXPECT_LE((T.rotation() - expected.R).cwiseAbs().maxCoeff(), tol);
  EXPECT_LE((T.translation() - expected.t).cwiseAbs().maxCoeff(), tol);
}

double relFrobenius(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) { return (A - B).norm() / B.norm(); }

std::vector<std::string> names(const FrameGraph&, const LookupResult& r) { return r.path_names; }

// ---------------------------------------------------------------------------------------------------------
// Course notes: tool in patient coordinates F_GH = F_BG^-1 F_BE F_EH (B tracker, G patient reference,
// E tool markers, H tool tip).
TEST(FrameGraph, CourseNotesToolInPatient) {
  std::mt19937 rng(11);
  const Eigen::Isometry3d F_BG = iso(randomRotation(rng), randomVec(rng, 1.0));
  const Eigen::Isometry3d F_BE = iso(randomRotation(rng), randomVec(rng, 1.0));
  const Eigen::Isometry3d F_EH = iso(Mat3::Identity(), Vec3(0.01, -0.02, 0.15));
  FrameGraph g;
  g.setTracked("B", "G");
  g.setTracked("B", "E");
  g.addStatic(StaticEdge::measured("E", "H", F_EH.linear(), F_EH.translation()));
  g.addTrackedSample("G", 1.0, Mat3(F_BG.linear()), Vec3(F_BG.translation()));
  g.addTrackedSample("E", 1.0, Mat3(F_BE.linear()), Vec3(F_BE.translation()));

  const Vec3 q_H(0.001, 0.002, -0.003);
  const LookupResult r = g.lookup("G", "H", 0.0, q_H);
  ASSERT_TRUE(r.ok()) << r.message;
  const Eigen::Isometry3d F_GH = F_BG.inverse() * F_BE * F_EH;
  expectTransformNear(r.T_target_source, F_GH, 1e-12);
  EXPECT_LT((r.point.point.position - F_GH * q_H).norm(), 1e-12);
  EXPECT_EQ(names(g, r), (std::vector<std::string>{"H", "E", "B", "G"}));
  EXPECT_EQ(r.stamp, Stamp(1.0));
}

// Course notes: an ultrasound target in CT coordinates F_CA = (F_BG F_GC)^-1 F_BD F_DU F_UA
// (D probe markers tracked, U image (probe calibration), A target in the image, C CT registered to G).
TEST(FrameGraph, CourseNotesUltrasoundTargetInCt) {
  std::mt19937 rng(12);
  const Eigen::Isometry3d F_BG = iso(randomRotation(rng), randomVec(rng, 1.0));
  const Eigen::Isometry3d F_GC = iso(randomRotation(rng), randomVec(rng, 0.3));
  const Eigen::Isometry3d F_BD = iso(randomRotation(rng), randomVec(rng, 1.0));
  const Eigen::Isometry3d F_DU = iso(randomRotation(rng), randomVec(rng, 0.1));
  const Eigen::Isometry3d F_UA = iso(Mat3::Identity(), Vec3(0.02, 0.03, 0.0));
  FrameGraph g;
  g.setTracked("B", "G");
  g.setTracked("B", "D");
  g.addStatic(StaticEdge::measured("G", "C", F_GC.linear(), F_GC.translation()));
  g.addStatic(StaticEdge::measured("D", "U", F_DU.linear(), F_DU.translation()));
  g.addStatic(StaticEdge::measured("U", "A", F_UA.linear(), F_UA.translation()));
  g.addTrackedSample("G", 2.0, Mat3(F_BG.linear()), Vec3(F_BG.translation()));
  g.addTrackedSample("D", 2.0, Mat3(F_BD.linear()), Vec3(F_BD.translation()));

  const LookupResult r = g.lookup("C", "A");
  ASSERT_TRUE(r.ok()) << r.message;
  const Eigen::Isometry3d F_CA = (F_BG * F_GC).inverse() * F_BD * F_DU * F_UA;
  expectTransformNear(r.T_target_source, F_CA, 1e-12);
  EXPECT_EQ(names(g, r), (std::vector<std::string>{"A", "U", "D", "B", "G", "C"}));
  // The reverse query is the inverse.
  const LookupResult back = g.lookup("A", "C");
  expectTransformNear(back.T_target_source, F_CA.inverse(), 1e-12);
  // Identity query.
  const LookupResult self = g.lookup("C", "C");
  ASSERT_TRUE(self.ok());
  expectTransformNear(self.T_target_source, Eigen::Isometry3d::Identity(), 0.0);
  EXPECT_EQ(names(g, self), (std::vector<std::string>{"C"}));
}

// ---------------------------------------------------------------------------------------------------------
// The ultrasound chain with uncertain edges, for the uncertainty tests.
struct UncertainScene {
  Mat3 R[5];
  Vec3 t[5];
  Mat6 cov[5];  // message convention; edges: B->G (tracked), G->C, B->D (tracked), D->U, U->A
  const char* parent[5] = {"B", "G", "B", "D", "U"};
  const char* child[5] = {"G", "C", "D", "U", "A"};
  FrameGraph g;

  explicit UncertainScene(unsigned seed) {
    std::mt19937 rng(seed);
    for (int k = 0; k < 5; ++k) {
      R[k] = randomRotation(rng);
      t[k] = randomVec(rng, k == 4 ? 0.05 : 0.5);
      cov[k] = randomCovariance(rng, 1e-3, 2e-3);
    }
    for (int k : {0, 2}) {
      g.setTracked(parent[k], child[k]);
      g.addTrackedSample(child[k], 1.0, R[k], t[k], cov[k]);
    }
    for (int k : {1, 3, 4}) g.addStatic(StaticEdge::measured(parent[k], child[k], R[k], t[k], cov[k]));
  }
  UncertainTransform edge(int k) const { return UncertainTransform::fromMessage(R[k], t[k], cov[k]); }
};

TEST(FrameGraph, ChainCovarianceEqualsCoreComposition) {
  UncertainScene s(21);
  const Vec3 q_A(0.01, -0.02, 0.005);
  const LookupResult r = s.g.lookup("C", "A", 0.0, q_A, 0.9);
  ASSERT_TRUE(r.ok()) << r.message;
  const UncertainTransform expected =
      (s.edge(0) * s.edge(1)).inverse() * (s.edge(2) * s.edge(3) * s.edge(4));
  EXPECT_LT(relFrobenius(r.T_target_source.covariance(), expected.covariance()), 1e-12);
  EXPECT_LT(relFrobenius(r.T_target_source.messageCovariance(), expected.messageCovariance()), 1e-12);
  const PointErrorReport expected_point = pointErrorReport(expected, q_A, 0.9);
  EXPECT_LT(relFrobenius(r.point.point.covariance, expected_point.point.covariance), 1e-12);
  EXPECT_NEAR(r.point.position.worst_case, expected_point.position.worst_case, 1e-15);
  EXPECT_NEAR(r.point.position.bound, expected_point.position.bound, 1e-15);
  EXPECT_NEAR(r.point.orientation.rms, expected_point.orientation.rms, 1e-15);
  EXPECT_EQ(r.T_target_source.errorSources().size(), 5u);
  EXPECT_GT(r.point.position.worst_case, r.point.position.bound);  // 3 sigma per component, summed
}

// The chain's first-order covariance against a Monte Carlo of the whole chain: perturb every edge in the
// message convention (t* = t + dt, R* = Exp(dtheta) R in its parent frame), compose exactly.
TEST(FrameGraph, ChainCovarianceAgreesWithMonteCarlo) {
  UncertainScene s(22);
  const Vec3 q_A(0.01, -0.02, 0.005);
  const LookupResult r = s.g.lookup("C", "A", 0.0, q_A);
  ASSERT_TRUE(r.ok()) << r.message;
  const Mat6 cov_model = r.T_target_source.messageCovariance();
  const Mat3 cov_point_model = r.point.point.covariance;
  const Mat3 R_CA = r.T_target_source.rotation();
  const Vec3 t_CA = r.T_target_source.translation();

  Eigen::Matrix<double, 6, 6> L[5];
  for (int k = 0; k < 5; ++k) L[k] = s.cov[k].llt().matrixL();
  std::mt19937 rng(2024);
  std::normal_distribution<double> n(0.0, 1.0);
  const int N = 100000;
  Mat6 acc = Mat6::Zero();
  Mat3 acc_point = Mat3::Zero();
  Vec6 mean = Vec6::Zero();
  Vec3 mean_point = Vec3::Zero();
  std::vector<Vec6> ms(N);
  std::vector<Vec3> ps(N);
  for (int i = 0; i < N; ++i) {
    Eigen::Isometry3d T[5];
    for (int k = 0; k < 5; ++k) {
      Vec6 z;
      for (int c = 0; c < 6; ++c) z(c) = n(rng);
      const Vec6 m = L[k] * z;
      T[k] = iso(expSO3(m.tail<3>()) * s.R[k], s.t[k] + m.head<3>());
    }
    const Eigen::Isometry3d T_CA = (T[0] * T[1]).inverse() * T[2] * T[3] * T[4];
    Vec6 m;
    m.head<3>() = T_CA.translation() - t_CA;
    m.tail<3>() = logSO3(T_CA.linear() * R_CA.transpose());
    ms[i] = m;
    ps[i] = T_CA * q_A;
    mean += m;
    mean_point += ps[i];
  }
  mean /= N;
  mean_point /= N;
  for (int i = 0; i < N; ++i) {
    acc += (ms[i] - mean) * (ms[i] - mean).transpose();
    acc_point += (ps[i] - mean_point) * (ps[i] - mean_point).transpose();
  }
  acc /= (N - 1);
  acc_point /= (N - 1);
  EXPECT_LT(relFrobenius(cov_model, acc), 0.03);
  EXPECT_LT(relFrobenius(cov_point_model, acc_point), 0.03);
  EXPECT_LT((mean_point - r.point.point.position).norm(), 1e-4);
}

// ---------------------------------------------------------------------------------------------------------
// Interpolation against constant angular and linear velocity: R(t) = Exp(w t) R0, p(t) = p0 + v t.
// Slerp between two samples of such a motion is exact, and so is linear translation.
TEST(FrameGraph, InterpolationMatchesConstantVelocityMotion) {
  const Vec3 w(0.3, -0.5, 0.8);  // rad/s
  const Vec3 v(0.05, 0.02, -0.1);  // m/s
  std::mt19937 rng(31);
  const Mat3 R0 = randomRotation(rng);
  const Vec3 p0(0.1, 0.2, 1.5);
  auto R_at = [&](double t) { return Mat3(expSO3(w * t) * R0); };
  auto p_at = [&](double t) { return Vec3(p0 + v * t); };
  const Mat6 cov0 = randomCovariance(rng, 1e-3, 1e-3), cov1 = randomCovariance(rng, 2e-3, 1e-3);

  FrameGraph g;
  g.setTracked("tracker", "body");
  const double dt = 0.01;  // 100 Hz
  for (int k = 0; k <= 100; ++k) {
    g.addTrackedSample("body", 10.0 + k * dt, R_at(10.0 + k * dt), p_at(10.0 + k * dt), (k % 2) ? cov1 : cov0);
  }
  std::uniform_real_distribution<double> u(10.0, 11.0);
  for (int i = 0; i < 200; ++i) {
    const double t = u(rng);
    const LookupResult r = g.lookup("tracker", "body", t);
    ASSERT_TRUE(r.ok()) << r.message;
    EXPECT_EQ(r.stamp, Stamp(t));
    expectTransformNear(r.T_target_source, iso(R_at(t), p_at(t)), 1e-9);
    // Covariance: linear in the message convention between the bracketing samples.
    const double k0 = std::floor((t - 10.0) / dt + 1e-12);
    const double s = (t - (10.0 + k0 * dt)) / dt;
    const Mat6& c0 = (static_cast<int>(k0) % 2) ? cov1 : cov0;
    const Mat6& c1 = (static_cast<int>(k0) % 2) ? cov0 : cov1;
    const Mat6 expected = (1.0 - s) * c0 + s * c1;
    EXPECT_LT(relFrobenius(r.T_target_source.messageCovariance(), expected), 1e-6) << "t " << t << " s " << s;
  }
  // Exact samples are returned exactly.
  const LookupResult exact = g.lookup("tracker", "body", 10.5);
  expectTransformNear(exact.T_target_source, iso(R_at(10.5), p_at(10.5)), 1e-12);
  // Within the extrapolation tolerance (1 ms) past the newest: the newest sample.
  const LookupResult edge = g.lookup("tracker", "body", 11.0005);
  ASSERT_TRUE(edge.ok()) << edge.message;
  expectTransformNear(edge.T_target_source, iso(R_at(11.0), p_at(11.0)), 1e-12);
}

TEST(FrameGraph, LatestCommonTime) {
  FrameGraph g;
  g.setTracked("tracker", "a");
  g.setTracked("tracker", "b");
  g.addStatic(StaticEdge::measured("a", "a_tip", Mat3::Identity(), Vec3(0, 0, 0.1)));
  for (int k = 0; k <= 10; ++k) g.addTrackedSample("a", 1.0 + 0.1 * k, expSO3(Vec3(0, 0, 0.1 * k)), Vec3(k, 0, 0));
  for (int k = 0; k <= 7; ++k) g.addTrackedSample("b", 1.05 + 0.1 * k, Mat3::Identity(), Vec3(0, k, 0));
  const LookupResult r = g.lookup("b", "a_tip");
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_EQ(r.stamp, Stamp(1.75));  // b's newest; a is interpolated there
  const LookupResult explicit_r = g.lookup("b", "a_tip", 1.75);
  expectTransformNear(r.T_target_source, explicit_r.T_target_source.pose(), 1e-15);
  EXPECT_NEAR(r.T_target_source.translation().x(), 7.5, 1e-9);
  // A static-only chain is time-independent.
  const LookupResult st = g.lookup("a", "a_tip");
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st.stamp, 0.0);
  // A single edge at time 0 is its newest sample.
  EXPECT_EQ(g.lookup("tracker", "a").stamp, Stamp(2.0));
}

// ---------------------------------------------------------------------------------------------------------
TEST(FrameGraph, TreeStructureRules) {
  FrameGraph g;
  g.addStatic(StaticEdge::measured("a", "b", Mat3::Identity(), Vec3::Zero()));
  g.addStatic(StaticEdge::measured("b", "c", Mat3::Identity(), Vec3::Zero()));
  auto expectTree = [&](auto&& f, const std::string& n1, const std::string& n2) {
    try {
      f();
      ADD_FAILURE() << "no TreeStructureError";
    } catch (const TreeStructureError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("'" + n1 + "'"), std::string::npos) << m;
      EXPECT_NE(m.find("'" + n2 + "'"), std::string::npos) << m;
    }
  };
  expectTree([&] { g.addStatic(StaticEdge::measured("x", "c", Mat3::Identity(), Vec3::Zero())); }, "x", "c");  // second parent
  expectTree([&] { g.addStatic(StaticEdge::measured("c", "a", Mat3::Identity(), Vec3::Zero())); }, "c", "a");  // loop
  expectTree([&] { g.addStatic(StaticEdge::measured("c", "c", Mat3::Identity(), Vec3::Zero())); }, "c", "c");  // self
  expectTree([&] { g.setTracked("tracker", "b"); }, "tracker", "b");                      // b is static
  g.setTracked("tracker", "body");
  expectTree([&] { g.replaceStatic(StaticEdge::measured("x", "body", Mat3::Identity(), Vec3::Zero())); }, "x", "body");
  expectTree([&] { g.setTracked("tracker2", "body"); }, "tracker2", "body");
  expectTree([&] { g.removeEdge("a", "c"); }, "a", "c");
  expectTree([&] { g.replaceStatic(StaticEdge::measured("a", "zzz", Mat3::Identity(), Vec3::Zero())); }, "a", "zzz");

  // Replacement (a re-registration) and removal.
  g.replaceStatic(StaticEdge::measured("a", "b", Mat3::Identity(), Vec3(1, 2, 3), Mat6::Identity() * 1e-6, std::nullopt, kDefaultBoundSigmas, Provenance{"2024-05-01T12:00:00Z", "paired_point", 6, 1e-3, ""}));
  const auto edges = g.staticEdges();
  bool found = false;
  for (const StaticEdge& e : edges) {
    if (e.child == "b") {
      found = true;
      EXPECT_EQ(e.parent, "a");
      EXPECT_EQ(e.provenance.method, "paired_point");
      EXPECT_EQ(e.provenance.samples, 6);
      EXPECT_LT((e.covariance() - Mat6::Identity() * 1e-6).norm(), 1e-18);
      EXPECT_LT((e.translation() - Vec3(1, 2, 3)).norm(), 1e-15);
    }
  }
  EXPECT_TRUE(found);
  EXPECT_NEAR(g.lookup("a", "c").T_target_source.translation().z(), 3.0, 1e-15);
  g.removeEdge("b", "c");
  EXPECT_EQ(g.tryLookup("a", "c").status, LookupStatus::NotConnected);
  EXPECT_EQ(g.edgeKind("c"), EdgeKind::None);
  g.addStatic(StaticEdge::measured("a", "c", Mat3::Identity(), Vec3::Zero()));  // c may get a new parent now
  EXPECT_EQ(g.tryLookup("b", "c").status, LookupStatus::Ok);
  // Re-parenting by replace must not close a loop.
  g.addStatic(StaticEdge::measured("b", "d", Mat3::Identity(), Vec3::Zero()));
  expectTree([&] { g.replaceStatic(StaticEdge::measured("d", "b", Mat3::Identity(), Vec3::Zero())); }, "d", "b");
  EXPECT_EQ(g.trackedEdges().size(), 1u);
}

TEST(FrameGraph, RepeatedStampReplacesNewestAndCounts) {
  FrameGraph g;
  g.setTracked("tracker", "body");
  EXPECT_EQ(g.addTrackedSample("body", 1.0, Mat3::Identity(), Vec3(1, 0, 0)), InsertResult::Inserted);
  EXPECT_EQ(g.addTrackedSample("body", 1.01, Mat3::Identity(), Vec3(2, 0, 0)), InsertResult::Inserted);
  EXPECT_EQ(g.addTrackedSample("body", 1.01, Mat3::Identity(), Vec3(3, 0, 0)), InsertResult::RepeatedStampReplaced);
  EXPECT_EQ(g.repeatedStamps(), 1u);
  EXPECT_EQ(g.trackedSamples("body").size(), 2u);
  EXPECT_DOUBLE_EQ(g.lookup("tracker", "body").T_target_source.translation().x(), 3.0);
  // Slightly older than the newest (within the time-jump tolerance): dropped and counted.
  EXPECT_EQ(g.addTrackedSample("body", 1.005, Mat3::Identity(), Vec3(9, 0, 0)), InsertResult::DroppedOutOfOrder);
  EXPECT_EQ(g.trackedEdges().front().dropped_out_of_order, 1u);
  EXPECT_EQ(g.trackedSamples("body").size(), 2u);
}

TEST(FrameGraph, PlaceholderEdgesAreUncalibratedUntilReplaced) {
  FrameGraph g;
  g.setTracked("tracker", "patient_ref");
  StaticEdge ct = StaticEdge::measured("patient_ref", "ct", Mat3::Identity(), Vec3::Zero(), Mat6::Identity() * 1e-4);
  ct.placeholder = true;
  g.addStatic(ct);
  g.addStatic(StaticEdge::measured("ct", "target", Mat3::Identity(), Vec3(0, 0, 0.05)));
  g.addTrackedSample("patient_ref", 1.0, Mat3::Identity(), Vec3::Zero(), Mat6::Identity() * 1e-8);
  LookupResult r = g.tryLookup("tracker", "target");
  ASSERT_EQ(r.status, LookupStatus::Uncalibrated);
  EXPECT_EQ(g.frameName(r.offending_child), "ct");
  EXPECT_NE(r.message.find("'patient_ref' -> 'ct'"), std::string::npos) << r.message;
  EXPECT_EQ(g.tryLookup("ct", "target").status, LookupStatus::Ok);  // a chain beside the placeholder is fine
  EXPECT_THROW(g.lookup("tracker", "target"), UncalibratedError);
  EXPECT_EQ(g.edgeKind("ct"), EdgeKind::Placeholder);
  for (const FrameInfo& f : g.listFrames()) {
    if (f.name == "ct") {
      EXPECT_EQ(f.status, LookupStatus::Uncalibrated);
    }
  }
  ct = StaticEdge::measured("patient_ref", "ct", Mat3::Identity(), Vec3(0.1, 0, 0), Mat6::Identity() * 1e-4);
  g.replaceStatic(ct);
  r = g.tryLookup("tracker", "target");
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_NEAR(r.T_target_source.translation().x(), 0.1, 1e-15);
}

TEST(FrameGraph, NonFiniteFiguresAreNeverValid) {
  // A covariance near overflow propagates to Inf: refused as NON_FINITE rather than reported with Inf figures.
  FrameGraph g;
  TrackedEdgeConfig edge;
  g.setTracked("tracker", "a", edge);
  g.addStatic(StaticEdge::measured("a", "tip", Mat3::Identity(), Vec3(0, 0, 0.2)));
  Mat6 huge = Mat6::Identity() * 1e306;
  g.addTrackedSample("a", 1.0, expSO3(Vec3(0.3, 0.2, 0.1)), Vec3(1e3, 0, 0), huge);
  const LookupResult r = g.tryLookup("tracker", "tip", 0.0, Vec3(1e3, 1e3, 1e3));
  EXPECT_EQ(r.status, LookupStatus::NonFinite) << r.message;
}

TEST(FrameGraph, RotationWarningWhenInterpolatingAcrossLargeRotations) {
  FrameGraph g;
  TrackedEdgeConfig edge;
  edge.default_covariance = Mat6::Identity() * 1e-8;
  edge.max_rotation_warning = 10.0 * M_PI / 180.0;
  g.setTracked("tracker", "a", edge);
  g.addTrackedSample("a", 1.0, Mat3::Identity(), Vec3::Zero());
  g.addTrackedSample("a", 1.1, expSO3(Vec3(0, 0, 20.0 * M_PI / 180.0)), Vec3::Zero());
  LookupResult r = g.tryLookup("tracker", "a", 1.05);
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_NEAR(r.max_interpolated_rotation, 20.0 * M_PI / 180.0, 1e-9);
  EXPECT_NE(r.warning.find("20 deg"), std::string::npos) << r.warning;
  EXPECT_NE(r.warning.find("'tracker' -> 'a'"), std::string::npos) << r.warning;
  r = g.tryLookup("tracker", "a", 1.1);  // an exact sample: no interpolation, no warning
  EXPECT_TRUE(r.warning.empty());
}

// 60 s at 1 kHz: the buffer stays bounded by age (10 s) and by count.
TEST(FrameGraph, BufferStaysBoundedAtOneKilohertz) {
  FrameGraph g;
  TrackedEdgeConfig by_age;
  by_age.rules.max_age = 1.0;
  g.setTracked("tracker", "fast", by_age);
  TrackedEdgeConfig by_count;
  by_count.rules.max_samples = 1000;
  g.setTracked("tracker", "capped", by_count);
  std::size_t max_fast = 0, max_capped = 0;
  for (int k = 0; k < 60000; ++k) {
    const double t = 1000.0 + k * 1e-3;
    g.addTrackedSample("fast", t, Mat3::Identity(), Vec3(k, 0, 0));
    g.addTrackedSample("capped", t, Mat3::Identity(), Vec3(k, 0, 0));
    if (k % 1000 == 999) {
      for (const TrackedEdgeInfo& e : g.trackedEdges()) {
        if (e.child == "fast") max_fast = std::max(max_fast, e.sample_count);
        if (e.child == "capped") max_capped = std::max(max_capped, e.sample_count);
      }
    }
  }
  EXPECT_LE(max_fast, 10001u);
  EXPECT_GE(max_fast, 9990u);
  EXPECT_EQ(max_capped, 1000u);
  const std::vector<TrackedSample> s = g.trackedSamples("fast");
  EXPECT_GE(s.front().stamp, s.back().stamp - 10.0 - 1e-9);
  EXPECT_EQ(s.back().stamp, Stamp(1000.0 + 59999 * 1e-3));
  // Order kept across the ring's wrap-around and growth.
  for (std::size_t k = 1; k < s.size(); ++k) ASSERT_GT(s[k].stamp, s[k - 1].stamp);
  // Interpolation still works in the oldest part of the buffer, and beyond it is refused.
  EXPECT_EQ(g.tryLookup("tracker", "fast", s.front().stamp + 0.0005).status, LookupStatus::Ok);
  EXPECT_EQ(g.tryLookup("tracker", "fast", s.front().stamp - 0.01).status, LookupStatus::Extrapolation);
}

// The per-thread memo never returns an answer the graph no longer gives: a random sequence of inserts,
// clock changes, lost reports, replacements and queries, against a graph without the memo.
TEST(FrameGraph, MemoAgreesWithUnmemoizedGraph) {
  FrameGraphConfig no_memo;
  no_memo.memoize_lookups = false;
  FrameGraph a, b(no_memo);
  std::mt19937 rng(41);
  std::uniform_int_distribution<int> op(0, 9);
  TrackedEdgeConfig cfg;
  cfg.rules.max_age = 0.05;
  for (FrameGraph* g : {&a, &b}) {
    g->setTracked("tracker", "pointer", cfg);
    g->addStatic(StaticEdge::measured("pointer", "tip", Mat3::Identity(), Vec3(0, 0, 0.1), Mat6::Identity() * 1e-6));
    g->addStatic(StaticEdge::measured("tracker", "ct", Mat3::Identity(), Vec3(1, 0, 0)));
  }
  double t = 1.0;
  int ok = 0, not_ok = 0;
  for (int i = 0; i < 3000; ++i) {
    const int o = op(rng);
    const Mat3 R = randomRotation(rng);
    const Vec3 p = randomVec(rng, 1.0);
    for (FrameGraph* g : {&a, &b}) {
      if (o <= 3) g->addTrackedSample("pointer", t, R, p);
      if (o == 4) g->setCurrentTime(t + 0.06);
      if (o == 5 && i % 7 == 0) g->markMissing("pointer", t);
      if (o == 6 && i % 5 == 0) g->replaceStatic(StaticEdge::measured("tracker", "ct", R, p));
    }
    if (o <= 5) t += 0.01;
    for (double q : {0.0, t - 0.015}) {
      const LookupResult ra = a.tryLookup("ct", "tip", q, Vec3(0.01, 0, 0));
      const LookupResult ra2 = a.tryLookup("ct", "tip", q, Vec3(0.01, 0, 0));  // memo hit when ok
      const LookupResult rb = b.tryLookup("ct", "tip", q, Vec3(0.01, 0, 0));
      ASSERT_EQ(ra.status, rb.status) << i;
      ASSERT_EQ(ra2.status, rb.status) << i;
      if (!rb.ok()) {
        ++not_ok;
        continue;
      }
      ++ok;
      ASSERT_EQ((ra2.T_target_source.translation() - rb.T_target_source.translation()).norm(), 0.0) << i;
      ASSERT_EQ((ra.point.point.covariance - rb.point.point.covariance).norm(), 0.0) << i;
      ASSERT_EQ(ra2.stamp, rb.stamp);
    }
  }
  EXPECT_GT(ok, 500);
  EXPECT_GT(not_ok, 100);
}

TEST(FrameGraph, UncalibratedComesBeforeNoDataOnEitherSide) {
  // The placeholder is on the target side, the body without data on the source side: UNCALIBRATED wins.
  FrameGraph g;
  g.setTracked("tracker", "pointer");
  g.setTracked("tracker", "patient_ref");
  g.addStatic(StaticEdge::measured("pointer", "pointer_tip", Mat3::Identity(), Vec3(0, 0, -0.16)));
  StaticEdge ct;
  ct.parent = "patient_ref";
  ct.child = "ct";
  ct.placeholder = true;
  g.addStatic(ct);
  EXPECT_EQ(g.tryLookup("ct", "pointer_tip").status, LookupStatus::Uncalibrated);
  EXPECT_EQ(g.tryLookup("pointer_tip", "ct").status, LookupStatus::Uncalibrated);
}

}  // namespace
}  // namespace surgnav
