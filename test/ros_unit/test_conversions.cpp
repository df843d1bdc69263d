// Message <-> core conversions (src/ros/conversions.cpp). No ROS master needed.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/frame_graph.h"
#include "surgnav/core/rotation.h"
#include "surgnav/ros/conversions.h"

namespace surgnav {
namespace {

using namespace surgnav::ros_conv;

// A valid symmetric PSD message-convention covariance with distinct entries (m^2, m rad, rad^2).
Mat6 sampleCovariance() {
  Mat6 A;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) A(i, j) = 0.01 * std::sin(1.0 + i * 6 + j);
  Mat6 C = A * A.transpose();
  C.diagonal().array() += 1e-6;
  return C;
}

Mat3 sampleRotation() { return rodrigues(Vec3(0.3, -0.5, 0.8), 0.7); }

template <typename Fn>
std::string thrownMessage(Fn fn) {
  try {
    fn();
  } catch (const InvalidInputError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("WRONG EXCEPTION TYPE: ") + e.what();
  }
  return "NOT THROWN";
}

geometry_msgs::Pose poseMsg(double x, double y, double z, double qx, double qy, double qz, double qw) {
  geometry_msgs::Pose p;
  p.position.x = x;
  p.position.y = y;
  p.position.z = z;
  p.orientation.x = qx;
  p.orientation.y = qy;
  p.orientation.z = qz;
  p.orientation.w = qw;
  return p;
}

TEST(Conversions, PointAndVectorRoundTrip) {
  const Vec3 v(1.5, -2.25, 3e-4);
  EXPECT_EQ(toEigen(toPointMsg(v)), v);
  EXPECT_EQ(toEigen(toVector3Msg(v)), v);
  const geometry_msgs::Point p = toPointMsg(v);
  EXPECT_EQ(p.x, 1.5);
  EXPECT_EQ(p.y, -2.25);
  EXPECT_EQ(p.z, 3e-4);
}

TEST(Conversions, QuaternionOrderXyzwOnHandCase) {
  // 90 deg about z: q = (x, y, z, w) = (0, 0, sqrt(1/2), sqrt(1/2)).
  const Mat3 Rz90 = rodrigues(Vec3::UnitZ(), M_PI / 2);
  const geometry_msgs::Pose p = toPoseMsg(Rz90, Vec3::Zero());
  const double h = std::sqrt(0.5);
  EXPECT_NEAR(p.orientation.x, 0.0, 1e-15);
  EXPECT_NEAR(p.orientation.y, 0.0, 1e-15);
  EXPECT_NEAR(p.orientation.z, h, 1e-15);
  EXPECT_NEAR(p.orientation.w, h, 1e-15);

  // And back: a message (0, 0, h, h) maps x to y.
  geometry_msgs::Quaternion qm;
  qm.x = 0.0;
  qm.y = 0.0;
  qm.z = h;
  qm.w = h;
  const Quat q = toEigen(qm);
  EXPECT_NEAR(q.w(), h, 1e-15);
  EXPECT_NEAR(q.z(), h, 1e-15);
  EXPECT_TRUE((q.toRotationMatrix() * Vec3::UnitX()).isApprox(Vec3::UnitY(), 1e-12));
  const geometry_msgs::Quaternion back = toQuaternionMsg(q);
  EXPECT_EQ(back.x, qm.x);
  EXPECT_EQ(back.y, qm.y);
  EXPECT_EQ(back.z, qm.z);
  EXPECT_EQ(back.w, qm.w);
}

TEST(Conversions, PoseAndTransformRoundTrip) {
  const Mat3 R = sampleRotation();
  const Vec3 t(0.1, -0.2, 0.35);
  const RigidPose a = toRigid(toPoseMsg(R, t), "pose");
  EXPECT_TRUE(a.R.isApprox(R, 1e-12));
  EXPECT_TRUE(a.t.isApprox(t, 1e-15));
  const RigidPose b = toRigid(toTransformMsg(R, t), "transform");
  EXPECT_TRUE(b.R.isApprox(R, 1e-12));
  EXPECT_TRUE(b.t.isApprox(t, 1e-15));
  // A message holding q and -q is the same rotation.
  geometry_msgs::Transform tf = toTransformMsg(R, t);
  tf.rotation.x = -tf.rotation.x;
  tf.rotation.y = -tf.rotation.y;
  tf.rotation.z = -tf.rotation.z;
  tf.rotation.w = -tf.rotation.w;
  EXPECT_TRUE(toRigid(tf, "transform").R.isApprox(R, 1e-12));
}

TEST(Conversions, ScaleAppliesToTranslationOnly) {
  const geometry_msgs::Pose p = poseMsg(100.0, -20.0, 3.0, 0, 0, 0, 1);  // mm
  const RigidPose r = toRigid(p, "pose of 'pointer'", 1e-3);
  EXPECT_TRUE(r.t.isApprox(Vec3(0.1, -0.02, 0.003), 1e-15));
  EXPECT_TRUE(r.R.isApprox(Mat3::Identity(), 1e-15));
  EXPECT_NE(thrownMessage([&] { toRigid(p, "pose of 'pointer'", 0.0); }).find("scale"), std::string::npos);
}

TEST(Conversions, BadQuaternionsRefusedNamingTheField) {
  const std::string zero =
      thrownMessage([] { toRigid(poseMsg(0, 0, 0, 0, 0, 0, 0), "pose of 'pointer'"); });
  EXPECT_NE(zero.find("pose of 'pointer'"), std::string::npos) << zero;
  EXPECT_NE(zero.find("orientation quaternion norm 0"), std::string::npos) << zero;

  const std::string half =
      thrownMessage([] { toRigid(poseMsg(0, 0, 0, 0, 0, 0, 0.5), "pose of 'pointer'"); });
  EXPECT_NE(half.find("pose of 'pointer': orientation quaternion norm 0.5"), std::string::npos) << half;

  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::string q_nan =
      thrownMessage([&] { toRigid(poseMsg(0, 0, 0, nan, 0, 0, 1), "pose of 'pointer'"); });
  EXPECT_NE(q_nan.find("pose of 'pointer': orientation quaternion is not finite"), std::string::npos) << q_nan;

  const std::string t_nan =
      thrownMessage([&] { toRigid(poseMsg(nan, 0, 0, 0, 0, 0, 1), "pose of 'pointer'"); });
  EXPECT_NE(t_nan.find("pose of 'pointer': position is not finite"), std::string::npos) << t_nan;

  geometry_msgs::Transform tf;
  tf.rotation.w = 0.5;
  const std::string tf_half = thrownMessage([&] { toRigid(tf, "edge 'ct'"); });
  EXPECT_NE(tf_half.find("edge 'ct': rotation quaternion norm 0.5"), std::string::npos) << tf_half;
  tf.rotation.w = 1.0;
  tf.translation.z = std::numeric_limits<double>::infinity();
  const std::string tf_inf = thrownMessage([&] { toRigid(tf, "edge 'ct'"); });
  EXPECT_NE(tf_inf.find("edge 'ct': translation is not finite"), std::string::npos) << tf_inf;

  // Tolerance is the caller's: 1.0005 passes 1e-2 but not 1e-4.
  EXPECT_NO_THROW(toRigid(poseMsg(0, 0, 0, 0, 0, 0, 1.0005), "p"));
  EXPECT_NE(thrownMessage([] { toRigid(poseMsg(0, 0, 0, 0, 0, 0, 1.0005), "p", 1.0, 1e-4); }).find("norm"),
            std::string::npos);
}

TEST(Conversions, NearUnitQuaternionIsNormalised) {
  const double h = std::sqrt(0.5);
  const double k = 1.004;  // norm 1.004, inside the default 1e-2
  const RigidPose r = toRigid(poseMsg(0, 0, 0, 0, 0, k * h, k * h), "pose");
  EXPECT_NEAR((r.R.transpose() * r.R - Mat3::Identity()).cwiseAbs().maxCoeff(), 0.0, 1e-15);
  EXPECT_NEAR(r.R.determinant(), 1.0, 1e-15);
  EXPECT_TRUE(r.R.isApprox(rodrigues(Vec3::UnitZ(), M_PI / 2), 1e-14));
}

TEST(Conversions, CovarianceArrayIsRowMajorOnHandCase) {
  boost::array<double, 36> a{};
  a[1 * 6 + 4] = 7.0;  // row dy, column dry
  a[4 * 6 + 1] = 7.0;
  a[0 * 6 + 5] = -3.0;  // row dx, column drz only (not symmetric: shows the order)
  const Mat6 m = toMat6(a);
  EXPECT_EQ(m(1, 4), 7.0);
  EXPECT_EQ(m(4, 1), 7.0);
  EXPECT_EQ(m(0, 5), -3.0);
  EXPECT_EQ(m(5, 0), 0.0);
  EXPECT_EQ(toArray36(m), a);

  boost::array<double, 9> b{};
  b[0 * 3 + 2] = 5.0;  // row x, column z
  const Mat3 m3 = toMat3(b);
  EXPECT_EQ(m3(0, 2), 5.0);
  EXPECT_EQ(m3(2, 0), 0.0);
  EXPECT_EQ(toArray9(m3), b);

  boost::array<double, 6> c{{1, 2, 3, 4, 5, 6}};
  EXPECT_EQ(toVec6(c)(3), 4.0);
}

TEST(Conversions, CovarianceFromVectorChecksSize) {
  std::vector<double> v(36, 0.0);
  v[1 * 6 + 4] = 2.0;
  EXPECT_EQ(toMat6(v, "covariance of 'pointer'")(1, 4), 2.0);
  const std::string short_msg = thrownMessage([] { toMat6(std::vector<double>(35, 0.0), "covariance of 'pointer'"); });
  EXPECT_NE(short_msg.find("covariance of 'pointer'"), std::string::npos) << short_msg;
  EXPECT_NE(short_msg.find("35"), std::string::npos) << short_msg;
  v[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(thrownMessage([&] { toMat6(v, "cov"); }).find("cov"), std::string::npos);
  EXPECT_EQ(toMat3(std::vector<double>(9, 1.0), "c")(2, 1), 1.0);
  EXPECT_NE(thrownMessage([] { toMat3(std::vector<double>(6, 0.0), "c3"); }).find("c3"), std::string::npos);
}

TEST(Conversions, ScaledCovarianceMillimetresToMetres) {
  Mat6 C_mm = Mat6::Zero();
  // Translation in mm^2, cross in mm rad, rotation in rad^2.
  C_mm.topLeftCorner<3, 3>() << 4.0, 1.0, 0.5, 1.0, 9.0, 0.2, 0.5, 0.2, 1.0;
  C_mm.topRightCorner<3, 3>() << 0.1, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.3;
  C_mm.bottomLeftCorner<3, 3>() = C_mm.topRightCorner<3, 3>().transpose();
  C_mm.bottomRightCorner<3, 3>() = 1e-4 * Mat3::Identity();
  const Mat6 C = scaledCovariance(toArray36(C_mm), 1e-3);
  const Mat3 tt = C.block(0, 0, 3, 3), tr = C.block(0, 3, 3, 3), rt = C.block(3, 0, 3, 3), rr = C.block(3, 3, 3, 3);
  EXPECT_TRUE(tt.isApprox(1e-6 * C_mm.block(0, 0, 3, 3), 1e-15));
  EXPECT_TRUE(tr.isApprox(1e-3 * C_mm.block(0, 3, 3, 3), 1e-15));
  EXPECT_TRUE(rt.isApprox(1e-3 * C_mm.block(3, 0, 3, 3), 1e-15));
  EXPECT_EQ(rr, Mat3(C_mm.block(3, 3, 3, 3)));
  EXPECT_DOUBLE_EQ(C(1, 1), 9e-6);   // (3 mm)^2 = (0.003 m)^2
  EXPECT_DOUBLE_EQ(C(1, 4), 2e-4);   // 0.2 mm rad = 2e-4 m rad
}

TEST(Conversions, UncertainTransformRoundTrip) {
  const Mat3 R = sampleRotation();
  const Vec3 t(0.4, 0.05, -1.2);
  const Mat6 C = sampleCovariance();
  const UncertainTransform T = toUncertainTransform(toTransformMsg(R, t), toArray36(C), "edge 'ct'");
  EXPECT_TRUE(T.rotation().isApprox(R, 1e-12));
  EXPECT_LT((T.messageCovariance() - C).cwiseAbs().maxCoeff(), 1e-12);

  const ros::Time stamp(1700000000, 250000000);
  const geometry_msgs::TransformStamped ts = toTransformStamped(T, "patient_ref", "ct", stamp);
  EXPECT_EQ(ts.header.frame_id, "patient_ref");
  EXPECT_EQ(ts.child_frame_id, "ct");
  EXPECT_EQ(ts.header.stamp, stamp);
  const UncertainTransform T2 =
      toUncertainTransform(ts.transform, toArray36(T.messageCovariance()), "edge 'ct' (again)");
  EXPECT_LT((T2.rotation() - T.rotation()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((T2.translation() - T.translation()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((T2.messageCovariance() - T.messageCovariance()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((T2.covariance() - T.covariance()).cwiseAbs().maxCoeff(), 1e-12);

  const geometry_msgs::PoseWithCovarianceStamped pc = toPoseWithCovarianceStamped(T, "patient_ref", stamp);
  EXPECT_EQ(pc.header.frame_id, "patient_ref");
  EXPECT_LT((toMat6(pc.pose.covariance) - C).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_TRUE(toRigid(pc.pose.pose, "pose").t.isApprox(t, 1e-15));
}

TEST(Conversions, UncertainTransformRefusesBadCovariance) {
  Mat6 C = sampleCovariance();
  C(0, 1) += 1.0;  // not symmetric
  const std::string asym =
      thrownMessage([&] { toUncertainTransform(toTransformMsg(Mat3::Identity(), Vec3::Zero()), toArray36(C), "edge 'ct'"); });
  EXPECT_EQ(asym.rfind("edge 'ct'", 0), 0u) << asym;
  EXPECT_NE(asym.find("covariance"), std::string::npos) << asym;

  Mat6 N = Mat6::Zero();
  N(2, 2) = -1.0;  // not PSD
  EXPECT_EQ(thrownMessage([&] {
              toUncertainTransform(toTransformMsg(Mat3::Identity(), Vec3::Zero()), toArray36(N), "edge 'ct'");
            }).rfind("edge 'ct'", 0),
            0u);
  geometry_msgs::Transform bad;
  bad.rotation.w = 0.5;
  EXPECT_NE(thrownMessage([&] { toUncertainTransform(bad, toArray36(Mat6::Zero()), "edge 'ct'"); })
                .find("edge 'ct': rotation quaternion norm 0.5"),
            std::string::npos);
}

TEST(Conversions, TimeRoundTrip) {
  // Exact both ways: integer nanoseconds (a double of seconds at 1.7e9 s would keep only ~0.24 us).
  const ros::Time t(1700000000, 123456789);
  EXPECT_EQ(toStamp(t).ns(), 1700000000123456789LL);
  const ros::Time back = toRosTime(toStamp(t));
  EXPECT_EQ(back.sec, t.sec);
  EXPECT_EQ(back.nsec, t.nsec);
  for (std::uint32_t nsec : {0u, 1u, 999999999u}) {
    const ros::Time u(4294967295u, nsec);  // the last second ros::Time holds
    EXPECT_EQ(toRosTime(toStamp(u)), u);
  }
  EXPECT_EQ(toRosTime(0.0), ros::Time(0, 0));
  EXPECT_EQ(toRosTime(2.5), ros::Time(2, 500000000));
  EXPECT_EQ(toRosTime(1.9999999999), ros::Time(2, 0));  // rounds to the next second, not nsec = 1e9
  EXPECT_NE(thrownMessage([] { toRosTime(-1.0); }).find("-1"), std::string::npos);
  EXPECT_NE(thrownMessage([] { toRosTime(std::numeric_limits<double>::quiet_NaN()); }).find("not finite"),
            std::string::npos);
  EXPECT_NE(thrownMessage([] { toRosTime(1e12); }).find("range"), std::string::npos);
}

TEST(Conversions, StatusMappingCoversEveryValue) {
  EXPECT_EQ(errorBoundStatus(LookupStatus::Ok), surgnav::ErrorBound::STATUS_OK);
  EXPECT_EQ(errorBoundStatus(LookupStatus::InvalidArgument), surgnav::ErrorBound::STATUS_ERROR);
  EXPECT_EQ(errorBoundStatus(LookupStatus::UnknownFrame), surgnav::ErrorBound::STATUS_UNKNOWN_FRAME);
  EXPECT_EQ(errorBoundStatus(LookupStatus::NotConnected), surgnav::ErrorBound::STATUS_NOT_CONNECTED);
  EXPECT_EQ(errorBoundStatus(LookupStatus::Stale), surgnav::ErrorBound::STATUS_STALE);
  EXPECT_EQ(errorBoundStatus(LookupStatus::Missing), surgnav::ErrorBound::STATUS_MISSING);
  EXPECT_EQ(errorBoundStatus(LookupStatus::Extrapolation), surgnav::ErrorBound::STATUS_EXTRAPOLATION);
  EXPECT_EQ(errorBoundStatus(LookupStatus::Gap), surgnav::ErrorBound::STATUS_EXTRAPOLATION);
}

// tracker -(tracked)-> pointer -(static)-> pointer_tip; tracker -(static)-> patient_ref.
void buildScene(FrameGraph& g) {
  TrackedEdgeConfig cfg;
  cfg.rules.max_age = 0.5;
  g.setTracked("tracker", "pointer", cfg);
  Mat6 C_tip = Mat6::Zero();
  C_tip.topLeftCorner<3, 3>() = 1e-8 * Mat3::Identity();
  g.addStatic(StaticEdge::measured("pointer", "pointer_tip", Mat3::Identity(), Vec3(0.0, 0.0, 0.15), C_tip));
  g.addStatic(StaticEdge::measured("tracker", "patient_ref", rodrigues(Vec3::UnitX(), 0.3), Vec3(0.2, 0.1, 1.0), sampleCovariance() * 1e-2));
  g.addTrackedSample("pointer", 100.5, sampleRotation(), Vec3(0.05, -0.1, 0.9), sampleCovariance() * 1e-3);
  g.setCurrentTime(100.6);
}

TEST(Conversions, LookupResponseMatchesCore) {
  FrameGraph g;
  buildScene(g);
  const Vec3 q(0.01, 0.02, 0.0);
  const LookupResult r = g.tryLookup("patient_ref", "pointer_tip", 0.0, q, 0.9);
  ASSERT_TRUE(r.ok()) << r.message;

  surgnav::LookupPose::Response res;
  res.rms = 123.0;  // overwritten
  fillLookupResponse(r, "patient_ref", "pointer_tip", res);
  EXPECT_TRUE(res.success);
  EXPECT_EQ(res.status, surgnav::ErrorBound::STATUS_OK);
  EXPECT_TRUE(res.message.empty());
  EXPECT_EQ(res.transform.header.frame_id, "patient_ref");
  EXPECT_EQ(res.transform.child_frame_id, "pointer_tip");
  EXPECT_EQ(toStamp(res.transform.header.stamp), Stamp(100.5));
  const RigidPose p = toRigid(res.transform.transform, "response");
  EXPECT_LT((p.R - r.T_target_source.rotation()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((p.t - r.T_target_source.translation()).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((toMat6(res.covariance) - r.T_target_source.messageCovariance()).cwiseAbs().maxCoeff(), 1e-18);
  EXPECT_TRUE(toEigen(res.point_in_target).isApprox(r.T_target_source.transformPoint(q), 1e-14));
  EXPECT_EQ(toMat3(res.point_covariance), r.point.point.covariance);
  EXPECT_EQ(res.rms, r.point.position.rms);
  EXPECT_GT(res.rms, 0.0);
  EXPECT_EQ(res.bound, r.point.position.bound);
  EXPECT_EQ(res.worst_case, r.point.position.worst_case);
  EXPECT_EQ(res.rotation_rms, r.point.orientation.rms);
  EXPECT_EQ(res.rotation_bound, r.point.orientation.bound);
  EXPECT_EQ(res.rotation_worst_case, r.point.orientation.worst_case);
  EXPECT_EQ(res.confidence, 0.9);
  EXPECT_NEAR(res.bound, std::sqrt(chi2inv3(0.9) * Eigen::SelfAdjointEigenSolver<Mat3>(r.point.point.covariance)
                                                        .eigenvalues()
                                                        .maxCoeff()),
              1e-15);
  // From target to source, both included.
  const std::vector<std::string> expected{"patient_ref", "tracker", "pointer", "pointer_tip"};
  EXPECT_EQ(res.path, expected);

  // The ErrorBound of the same result carries the same numbers.
  const surgnav::ErrorBound eb = toErrorBound(r, "tip", "patient_ref", "pointer_tip", q, 0.9);
  EXPECT_TRUE(eb.valid);
  EXPECT_EQ(eb.status, surgnav::ErrorBound::STATUS_OK);
  EXPECT_EQ(eb.header.frame_id, "patient_ref");
  EXPECT_EQ(eb.header.stamp, res.transform.header.stamp);
  EXPECT_EQ(eb.name, "tip");
  EXPECT_EQ(eb.target_frame, "patient_ref");
  EXPECT_EQ(eb.source_frame, "pointer_tip");
  EXPECT_EQ(toEigen(eb.point_in_source), q);
  EXPECT_EQ(eb.point, res.point_in_target);
  EXPECT_EQ(eb.point_covariance, res.point_covariance);
  EXPECT_EQ(eb.pose_covariance, res.covariance);
  EXPECT_EQ(eb.transform, res.transform.transform);
  EXPECT_EQ(eb.rms, res.rms);
  EXPECT_EQ(eb.bound, res.bound);
  EXPECT_EQ(eb.worst_case, res.worst_case);
  EXPECT_EQ(eb.rotation_rms, res.rotation_rms);
  EXPECT_EQ(eb.rotation_bound, res.rotation_bound);
  EXPECT_EQ(eb.rotation_worst_case, res.rotation_worst_case);
  EXPECT_EQ(eb.confidence, 0.9);
  EXPECT_EQ(eb.path, expected);
}

TEST(Conversions, StaticChainLookupHasStampZero) {
  FrameGraph g;
  buildScene(g);
  const LookupResult r = g.tryLookup("pointer", "pointer_tip");
  ASSERT_TRUE(r.ok()) << r.message;
  surgnav::LookupPose::Response res;
  fillLookupResponse(r, "pointer", "pointer_tip", res);
  EXPECT_EQ(res.transform.header.stamp, ros::Time(0, 0));
  EXPECT_NEAR(res.transform.transform.translation.z, 0.15, 1e-15);
  EXPECT_EQ(res.confidence, kDefaultConfidence);
}

void expectAllNumbersZero(const surgnav::ErrorBound& eb) {
  EXPECT_EQ(eb.point.x, 0.0);
  EXPECT_EQ(eb.point.y, 0.0);
  EXPECT_EQ(eb.point.z, 0.0);
  for (double v : eb.point_covariance) EXPECT_EQ(v, 0.0);
  for (double v : eb.pose_covariance) EXPECT_EQ(v, 0.0);
  EXPECT_EQ(eb.transform.translation.x, 0.0);
  EXPECT_EQ(eb.transform.translation.y, 0.0);
  EXPECT_EQ(eb.transform.translation.z, 0.0);
  EXPECT_EQ(eb.rms, 0.0);
  EXPECT_EQ(eb.bound, 0.0);
  EXPECT_EQ(eb.worst_case, 0.0);
  EXPECT_EQ(eb.rotation_rms, 0.0);
  EXPECT_EQ(eb.rotation_bound, 0.0);
  EXPECT_EQ(eb.rotation_worst_case, 0.0);
}

TEST(Conversions, ErrorBoundOfFailingLookupIsInvalid) {
  FrameGraph g;
  buildScene(g);
  const Vec3 q(0.0, 0.0, 0.01);

  // STALE: the pointer's newest sample (100.5 s) is 2.5 s old at now = 103 s (max_age 0.5 s).
  g.setCurrentTime(103.0);
  const LookupResult stale = g.tryLookup("patient_ref", "pointer_tip", 0.0, q, 0.95);
  ASSERT_EQ(stale.status, LookupStatus::Stale);
  const surgnav::ErrorBound eb = toErrorBound(stale, "tip", "patient_ref", "pointer_tip", q, 0.95);
  EXPECT_FALSE(eb.valid);
  EXPECT_EQ(eb.status, surgnav::ErrorBound::STATUS_STALE);
  EXPECT_EQ(eb.message, stale.message);
  EXPECT_NE(eb.message.find("pointer"), std::string::npos) << eb.message;
  EXPECT_EQ(eb.name, "tip");
  EXPECT_EQ(eb.header.frame_id, "patient_ref");
  EXPECT_EQ(toEigen(eb.point_in_source), q);
  expectAllNumbersZero(eb);

  surgnav::LookupPose::Response res;
  fillLookupResponse(stale, "patient_ref", "pointer_tip", res);
  EXPECT_FALSE(res.success);
  EXPECT_EQ(res.status, surgnav::ErrorBound::STATUS_STALE);
  EXPECT_EQ(res.message, stale.message);
  EXPECT_EQ(res.rms, 0.0);
  EXPECT_EQ(res.bound, 0.0);
  EXPECT_EQ(res.worst_case, 0.0);
  for (double v : res.covariance) EXPECT_EQ(v, 0.0);

  // UNKNOWN_FRAME.
  const LookupResult unknown = g.tryLookup("patient_ref", "no_such_frame");
  const surgnav::ErrorBound eu = toErrorBound(unknown, "w", "patient_ref", "no_such_frame", q, 0.95);
  EXPECT_FALSE(eu.valid);
  EXPECT_EQ(eu.status, surgnav::ErrorBound::STATUS_UNKNOWN_FRAME);
  EXPECT_NE(eu.message.find("no_such_frame"), std::string::npos);

  // A failed result that still holds numbers from an earlier success (a reused LookupResult): not copied.
  LookupResult reused = g.tryLookup("pointer", "pointer_tip", 0.0, q, 0.95);
  ASSERT_TRUE(reused.ok());
  ASSERT_GT(reused.point.position.rms, 0.0);
  reused.status = LookupStatus::Gap;
  reused.message = "gap";
  const surgnav::ErrorBound eg = toErrorBound(reused, "w", "pointer", "pointer_tip", q, 0.95);
  EXPECT_FALSE(eg.valid);
  EXPECT_EQ(eg.status, surgnav::ErrorBound::STATUS_EXTRAPOLATION);
  expectAllNumbersZero(eg);
}

// A watch reuses one ErrorBound (fillErrorBound): whatever it held before, each fill equals a fresh toErrorBound
// of the same result: a failure after a success carries none of the success's numbers, and a success after a
// failure, or with a shorter path, none of the failure's text or path.
TEST(Conversions, ReusedErrorBoundEqualsAFreshOne) {
  FrameGraph g;
  buildScene(g);
  const Vec3 q(0.0, 0.0, 0.01);
  const LookupResult long_ok = g.tryLookup("patient_ref", "pointer_tip", 0.0, q, 0.9);
  const LookupResult short_ok = g.tryLookup("pointer", "pointer_tip", 0.0, q, 0.95);
  g.setCurrentTime(103.0);
  const LookupResult stale = g.tryLookup("patient_ref", "pointer_tip", 0.0, q, 0.95);
  ASSERT_TRUE(long_ok.ok()) << long_ok.message;
  ASSERT_TRUE(short_ok.ok()) << short_ok.message;
  ASSERT_EQ(stale.status, LookupStatus::Stale);
  surgnav::ErrorBound reused;
  struct Step {
    const LookupResult* r;
    const char* target;
    const char* source;
    double confidence;
  };
  const Step steps[] = {{&long_ok, "patient_ref", "pointer_tip", 0.9}, {&stale, "patient_ref", "pointer_tip", 0.95},
                        {&long_ok, "patient_ref", "pointer_tip", 0.9}, {&short_ok, "pointer", "pointer_tip", 0.95},
                        {&stale, "patient_ref", "pointer_tip", 0.95},  {&short_ok, "pointer", "pointer_tip", 0.95}};
  for (const Step& st : steps) {
    fillErrorBound(*st.r, "w", st.target, st.source, q, st.confidence, reused);
    const surgnav::ErrorBound fresh = toErrorBound(*st.r, "w", st.target, st.source, q, st.confidence);
    EXPECT_TRUE(reused == fresh) << "after " << toString(st.r->status) << " " << st.target << " <- " << st.source;
    if (!st.r->ok()) expectAllNumbersZero(reused);
  }
}

TEST(Conversions, RegisterResponse) {
  RegistrationProblem prob;
  const Mat3 R = sampleRotation();
  const Vec3 t(0.01, 0.02, -0.03);
  prob.moving_points = {Vec3(0, 0, 0), Vec3(0.1, 0, 0), Vec3(0, 0.1, 0), Vec3(0, 0, 0.1), Vec3(0.05, 0.07, 0.02)};
  const std::vector<Vec3> noise = {Vec3(1e-4, 0, 0), Vec3(0, -1e-4, 0), Vec3(0, 0, 2e-4), Vec3(-1e-4, 1e-4, 0),
                                   Vec3(0, 0, -1e-4)};
  for (std::size_t i = 0; i < prob.moving_points.size(); ++i)
    prob.fixed_points.push_back(R * prob.moving_points[i] + t + noise[i]);
  prob.fle_rms = 2e-4;
  prob.targets = {Vec3(0.02, 0.03, 0.2)};
  const RegistrationResult r = registerPoints(prob);

  surgnav::RegisterPoints::Response res;
  fillRegisterResponse(r, res);
  EXPECT_TRUE(res.success);
  const RigidPose p = toRigid(res.transform, "registration");
  EXPECT_LT((p.R - r.T_fixed_moving.rotation()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((toMat6(res.covariance) - r.T_fixed_moving.messageCovariance()).cwiseAbs().maxCoeff(), 1e-20);
  EXPECT_EQ(res.fre_rms, r.fre_rms);
  ASSERT_EQ(res.residuals.size(), 5u);
  for (std::size_t i = 0; i < 5; ++i) EXPECT_EQ(res.residuals[i], r.residuals[i].norm());
  ASSERT_EQ(res.tre_rms.size(), 1u);
  EXPECT_EQ(res.tre_rms[0], r.targets[0].tre_rms);
  ASSERT_EQ(res.targets_in_fixed.size(), 1u);
  EXPECT_EQ(toEigen(res.targets_in_fixed[0]), r.targets[0].position_fixed);
  EXPECT_EQ(res.fle_rms_used, 2e-4);
  EXPECT_FALSE(res.stored);
}

TEST(Conversions, PivotResponse) {
  PivotCalibrationResult r;
  r.tip_offset = Vec3(0.001, -0.002, 0.15);
  r.pivot_point = Vec3(0.1, 0.2, 1.1);
  r.residual_rms = 3e-4;
  r.tip_covariance << 1e-8, 1e-9, 0, 1e-9, 2e-8, 0, 0, 0, 3e-8;
  r.poses_used = 40;
  r.poses_rejected = 2;
  r.angular_spread = 0.6;
  r.condition_number = 4.5;
  r.warnings = {"a", "b"};
  surgnav::CalibratePivot::Response res;
  fillPivotResponse(r, res);
  EXPECT_TRUE(res.success);
  EXPECT_EQ(res.message, "a; b");
  EXPECT_EQ(toEigen(res.tip_offset), r.tip_offset);
  EXPECT_EQ(toEigen(res.pivot_point), r.pivot_point);
  EXPECT_EQ(res.residual_rms, 3e-4);
  EXPECT_EQ(res.tip_covariance[1], 1e-9);
  EXPECT_EQ(res.tip_covariance[4], 2e-8);
  EXPECT_EQ(res.poses_used, 40u);
  EXPECT_EQ(res.poses_rejected, 2u);
  EXPECT_EQ(res.angular_spread, 0.6);
  EXPECT_EQ(res.condition_number, 4.5);
  EXPECT_FALSE(res.stored);
}

}  // namespace
}  // namespace surgnav
