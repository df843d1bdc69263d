// The simulator's second patient reference, its scripted bump of the first reference and the landmark rests
// (sim_scenario.h): the ground truth the consistency demo (make demo SCENARIO=bump) is judged against.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "surgnav/core/body_error_model.h"
#include "surgnav/core/consistency.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/sim/sim_scenario.h"

using namespace surgnav;
using namespace surgnav::sim;

namespace {

constexpr double kDeg = M_PI / 180.0;

/// The relation patient_ref -> patient_ref2 seen from the tracker-frame truth (what a tracker would measure).
RigidPose relation(const SimTruth& g) { return g.pose(SimBody::PatientRef).inverse() * g.pose(SimBody::PatientRef2); }

/// [t_a - t_b; Log(R_a R_b^T)]: the consistency check's discrepancy of two relations (consistency.h).
Vec6 difference(const RigidPose& a, const RigidPose& b) {
  Vec6 z;
  z << a.t - b.t, logSO3(a.R * b.R.transpose());
  return z;
}

/// A bump 3 mm along a tilted direction and 1 deg about a tilted axis, at 60 s, over 50 ms.
SimScenarioConfig bumpConfig() {
  SimScenarioConfig c;
  c.bump_time = 60.0;
  c.bump_duration = 0.05;
  c.bump_translation = 3e-3;
  c.bump_direction = Vec3(0.2, 1.0, -0.5);
  c.bump_rotation = 1.0 * kDeg;
  c.bump_axis = Vec3(1.0, 0.3, 0.0);
  return c;
}

}  // namespace

TEST(SimSecondReference, RigidOnThePatientAndBreathing) {
  const SimScenario sc;
  EXPECT_FALSE(sc.config().bumpEnabled());
  const RigidPose& T_ref_ref2 = sc.config().T_patient_ref2;
  EXPECT_GT(T_ref_ref2.t.norm(), 0.05);  // a few cm from the first reference
  EXPECT_LT(T_ref_ref2.t.norm(), 0.15);
  const Vec3 p0 = sc.truth(0.0).pose(SimBody::PatientRef2).t;
  double breathing = 0.0;
  for (double t = 0.0; t < sc.totalDuration(); t += 0.01) {
    const SimTruth g = sc.truth(t);
    ASSERT_TRUE(g.isVisible(SimBody::PatientRef2)) << "t " << t;  // no occlusion episodes by default
    const RigidPose r = relation(g);
    ASSERT_LT((r.t - T_ref_ref2.t).norm(), 1e-12) << "t " << t;
    ASSERT_LT(rotationAngleBetween(r.R, T_ref_ref2.R), 1e-12) << "t " << t;
    ASSERT_LT((g.T_patient_ref_ref2.t - T_ref_ref2.t).norm(), 1e-15);
    breathing = std::max(breathing, (g.pose(SimBody::PatientRef2).t - p0).norm());
  }
  EXPECT_GT(breathing, 1.0e-3);  // it moves with the patient (1.5 mm peak breathing)
  EXPECT_LT(breathing, 2.5e-3);
  // Its marker plane (x = 0 in the scene) faces the camera like the first reference's: normal towards +z.
  EXPECT_GT((sc.truth(30.0).pose(SimBody::PatientRef2).R * Vec3::UnitX()).z(), 0.9);
  EXPECT_STREQ(frameName(SimBody::PatientRef2), "patient_ref2");
  SimBody b;
  ASSERT_TRUE(bodyFromFrameName("patient_ref2", b));
  EXPECT_EQ(b, SimBody::PatientRef2);
}

TEST(SimBump, RelationConstantBeforeAndChangedByTheBumpAfter) {
  const SimScenarioConfig c = bumpConfig();
  const SimScenario sc(c);
  ASSERT_TRUE(sc.config().bumpEnabled());
  const RigidPose before = sc.config().T_patient_ref2;
  for (double t = 0.0; t < c.bump_time; t += 0.01) {
    const RigidPose r = relation(sc.truth(t));
    ASSERT_LT(difference(r, before).norm(), 1e-12) << "t " << t;
  }
  // After the ramp: constant again, moved by the bump. z = difference(B^-1 T, T) with B = (Exp(w), d):
  // translation Exp(-w)(t2 - d) - t2, rotation -w.
  const Vec6 z = sc.bumpRelationChange();
  const Vec3 w = c.bump_rotation * c.bump_axis.normalized();
  const Vec3 d = c.bump_translation * c.bump_direction.normalized();
  EXPECT_LT((z.tail<3>() + w).norm(), 1e-12);
  EXPECT_LT((z.head<3>() - (expSO3(-w) * (before.t - d) - before.t)).norm(), 1e-12);
  EXPECT_NEAR(z.tail<3>().norm(), 1.0 * kDeg, 1e-12);
  // 3 mm of translation plus the 1 deg turn's lever arm on the 9 cm between the references.
  EXPECT_GT(z.head<3>().norm(), 2e-3);
  EXPECT_LT(z.head<3>().norm(), 3e-3 + 1.0 * kDeg * before.t.norm() + 1e-9);
  for (double t = c.bump_time + c.bump_duration; t < sc.totalDuration(); t += 0.01) {
    const SimTruth g = sc.truth(t);
    ASSERT_LT((difference(relation(g), before) - z).norm(), 1e-12) << "t " << t;
    ASSERT_LT(difference(g.T_patient_ref_ref2, relation(g)).norm(), 1e-12);
  }
  // During the ramp the change grows monotonically from 0 to z.
  // (an integer step count: accumulating t += 0.002 would stop short of the end of the ramp)
  double last = 0.0;
  for (int k = 0; k <= 25; ++k) {
    const double t = c.bump_time + c.bump_duration * k / 25.0;
    const double size = difference(relation(sc.truth(t)), before).norm();
    EXPECT_GE(size, last - 1e-15);
    last = size;
  }
  EXPECT_NEAR(last, z.norm(), 1e-9);
}

TEST(SimBump, PureTranslationChangesTheRelationByItsSize) {
  SimScenarioConfig c;
  c.bump_time = 50.0;
  c.bump_duration = 0.0;  // a step
  c.bump_translation = 2e-3;
  c.bump_direction = Vec3(0.0, 0.0, 1.0);
  const SimScenario sc(c);
  const Vec6 z = difference(relation(sc.truth(50.0)), sc.config().T_patient_ref2);
  EXPECT_NEAR(z.head<3>().norm(), 2e-3, 1e-12);
  EXPECT_LT(z.tail<3>().norm(), 1e-12);
  EXPECT_LT((z - sc.bumpRelationChange()).norm(), 1e-12);
  EXPECT_LT(difference(relation(sc.truth(49.999)), sc.config().T_patient_ref2).norm(), 1e-12);
}

TEST(SimBump, OnlyTheFirstReferenceMoves) {
  // The anatomy, the pointer, the probe and the second reference do not know about the bump; the first reference
  // stays displaced relative to the patient, also when a looping simulator wraps the script's time.
  const SimScenario plain, bumped(bumpConfig());
  const double tb = bumpConfig().bump_time;
  for (double t = 0.0; t < plain.totalDuration(); t += 0.05) {
    const SimTruth a = plain.truth(t), b = bumped.truth(t);
    for (SimBody body : {SimBody::Pointer, SimBody::UsProbe, SimBody::PatientRef2}) {
      ASSERT_LT((a.pose(body).t - b.pose(body).t).norm(), 1e-12) << frameName(body) << " t " << t;
      ASSERT_LT(rotationAngleBetween(a.pose(body).R, b.pose(body).R), 1e-12);
    }
    ASSERT_LT((a.tip_ct - b.tip_ct).norm(), 1e-12);
    ASSERT_LT((a.tip_tracker - b.tip_tracker).norm(), 1e-12);
    const double moved = (a.pose(SimBody::PatientRef).t - b.pose(SimBody::PatientRef).t).norm();
    if (t < tb) {
      ASSERT_EQ(moved, 0.0) << "t " << t;
    } else if (t >= tb + 0.05) {
      ASSERT_GT(moved, 2e-3) << "t " << t;
      // tip_ref is in the bumped reference's frame.
      ASSERT_LT((b.pose(SimBody::PatientRef) * b.tip_ref - b.tip_tracker).norm(), 1e-12);
    }
  }
  SimTruth wrapped;
  bumped.truth(10.0, plain.totalDuration() + 10.0, wrapped);  // second run of the script, after the bump
  EXPECT_LT((difference(relation(wrapped), bumped.config().T_patient_ref2) - bumped.bumpRelationChange()).norm(),
            1e-12);
  const RigidPose B = bumped.bumpDisplacement(1e6);
  EXPECT_NEAR(B.t.norm(), 3e-3, 1e-15);
  EXPECT_NEAR(rotationAngleBetween(B.R, Mat3::Identity()), 1.0 * kDeg, 1e-12);
  EXPECT_EQ(bumped.bumpDisplacement(tb - 1e-9).t.norm(), 0.0);
}

TEST(SimBump, CaughtByTheCoreCheckWithTheSceneErrorModel) {
  // The consistency scene's two marker bodies measured by the simulator's noise model: the relation of two
  // independent measurements follows the check's chi-square (mean d2 = 6) before the bump, and the bump
  // lifts d2 far above chi2inv(0.999, 6).
  const SceneConfig scene = loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/consistency_scene.yaml");
  const TrackedBodyConfig* ref = scene.findTrackedBody("patient_ref");
  const TrackedBodyConfig* ref2 = scene.findTrackedBody("patient_ref2");
  ASSERT_TRUE(ref && ref2);
  ASSERT_EQ(scene.consistency_checks.size(), 1u);
  const double confidence = scene.consistency_checks[0].confidence;
  for (const TrackedBodyConfig& b : scene.tracked_bodies) {
    SimBody body;
    EXPECT_TRUE(bodyFromFrameName(b.frame, body)) << b.frame << " is not scripted";
  }
  const MarkerPoseSimulator sim1(ref->error_model.markers, ref->error_model.fle_rms);
  const MarkerPoseSimulator sim2(ref2->error_model.markers, ref2->error_model.fle_rms);
  const BodyErrorModel m1 = markerBodyErrorModel(ref->error_model.markers, ref->error_model.fle_rms);
  const BodyErrorModel m2 = markerBodyErrorModel(ref2->error_model.markers, ref2->error_model.fle_rms);
  const SimScenario sc(bumpConfig());
  std::mt19937 rng(3);
  auto measured = [&](const SimTruth& g) {
    const RigidPose a = sim1.measure(g.pose(SimBody::PatientRef), rng);
    const RigidPose b = sim2.measure(g.pose(SimBody::PatientRef2), rng);
    return bodyPoseWithCovariance(a.R, a.t, m1).inverse() * bodyPoseWithCovariance(b.R, b.t, m2);
  };
  const int n = 4000;
  double sum_d2 = 0.0, min_after = 1e300;
  int alarms = 0;
  for (int i = 0; i < n; ++i) {
    const UncertainTransform x = measured(sc.truth(30.0 + 0.007 * i));  // before the bump
    const UncertainTransform y = measured(sc.truth(30.0 + 0.007 * i));
    const TransformDiscrepancy d = transformDiscrepancy(x, y, confidence);
    sum_d2 += d.d2;
    alarms += d.consistent ? 0 : 1;
    const UncertainTransform after = measured(sc.truth(61.0 + 0.007 * i));
    min_after = std::min(min_after, transformDiscrepancy(after, x, confidence).d2);
  }
  EXPECT_NEAR(sum_d2 / n, 6.0, 0.3);  // chi2(6): mean 6, standard error of the mean sqrt(12 / n) = 0.055
  EXPECT_LE(alarms, 15);               // expected n (1 - confidence) = 4
  EXPECT_GT(min_after, chi2inv(confidence, 6));
}

TEST(SimLandmarkRests, TimelineAndStillOnTheLandmark) {
  SimScenarioConfig c;
  c.landmark_rest_duration = 4.0;
  const SimScenario sc(c);
  // 100 s + two landmark rests and their two extra transfers.
  EXPECT_NEAR(sc.totalDuration(), 100.0 + 2 * 4.0 + 2 * 1.5, 1e-9);
  const SimPhase& l0 = sc.findPhase(SimPhaseKind::Landmark, 0);
  const SimPhase& l1 = sc.findPhase(SimPhaseKind::Landmark, 1);
  const SimPhase& trace = sc.findPhase(SimPhaseKind::Trace);
  EXPECT_EQ(l0.name, "landmark 0");
  EXPECT_EQ(l1.name, "landmark 1");
  EXPECT_NEAR(l0.start, 46.5, 1e-9);  // after fiducial 5 (ends at 45) and a transfer
  EXPECT_NEAR(trace.start, l0.end + 1.5, 1e-9);
  EXPECT_NEAR(l1.start, trace.end + 1.5, 1e-9);
  EXPECT_NEAR(l1.end, sc.totalDuration(), 1e-9);
  EXPECT_EQ(sc.phaseAt(l0.start + 1.0).name, "landmark 0");
  for (const SimPhase* p : {&l0, &l1}) {
    const RigidPose first = sc.pointerPoseInRef(p->start);
    for (double t = p->start; t < p->end; t += 1.0 / 60.0) {
      const SimTruth g = sc.truth(t);
      EXPECT_LT((g.tip_ref - sc.landmarkRef()).norm(), 1e-12) << p->name << " t " << t;
      EXPECT_LT((g.tip_ct - sc.landmarkCt()).norm(), 1e-12);
      EXPECT_LT((g.T_patient_ref_pointer.R - first.R).norm(), 1e-12);
      EXPECT_TRUE(g.isVisible(SimBody::Pointer));
      EXPECT_TRUE(g.isVisible(SimBody::PatientRef));
    }
  }
  // The landmark is not one of the fiducials (an independent verification of the registration).
  for (const Vec3& f : sc.fiducialsRef()) EXPECT_GT((f - sc.landmarkRef()).norm(), 0.02);
  EXPECT_LT((sc.T_patient_ref_ct() * sc.landmarkCt() - sc.landmarkRef()).norm(), 1e-12);
  // Continuous over the whole timeline, through the trace's exit with its wobble.
  SimTruth prev = sc.truth(0.0), g;
  for (double t = 0.001; t < sc.totalDuration(); t += 0.001) {
    sc.truth(t, g);
    ASSERT_LT((g.tip_tracker - prev.tip_tracker).norm(), 1e-3) << "t " << t;
    ASSERT_LT(rotationAngleBetween(g.pose(SimBody::Pointer).R, prev.pose(SimBody::Pointer).R), 0.5 * kDeg)
        << "t " << t;
    prev = g;
  }
  // The default timeline has no rest.
  EXPECT_THROW(SimScenario().findPhase(SimPhaseKind::Landmark, 0), InvalidInputError);
}

TEST(SimBump, RejectsBadConfigNamingTheField) {
  auto message = [](const SimScenarioConfig& c) {
    try {
      SimScenario sc(c);
    } catch (const InvalidInputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  SimScenarioConfig c = bumpConfig();
  c.bump_direction = Vec3::Zero();
  EXPECT_NE(message(c).find("bump_direction"), std::string::npos) << message(c);
  c = bumpConfig();
  c.bump_axis = Vec3(NAN, 0, 0);
  EXPECT_NE(message(c).find("bump_axis"), std::string::npos);
  c = bumpConfig();
  c.bump_rotation = M_PI;
  EXPECT_NE(message(c).find("bump_rotation"), std::string::npos);
  c = bumpConfig();
  c.bump_translation = -1e-3;
  EXPECT_NE(message(c).find("bump_translation"), std::string::npos);
  c = bumpConfig();
  c.bump_time = NAN;
  EXPECT_NE(message(c).find("bump_time"), std::string::npos);
  c = bumpConfig();
  c.bump_duration = -0.1;
  EXPECT_NE(message(c).find("bump_duration"), std::string::npos);
  c = SimScenarioConfig();
  c.landmark_rest_duration = -1.0;
  EXPECT_NE(message(c).find("landmark_rest_duration"), std::string::npos);
  c = SimScenarioConfig();
  c.T_patient_ref2.R(0, 0) = 2.0;
  EXPECT_NE(message(c).find("T_patient_ref2"), std::string::npos);
  // A zero direction is fine when nothing translates (only the rotation is bumped).
  c = bumpConfig();
  c.bump_translation = 0.0;
  c.bump_direction = Vec3::Zero();
  EXPECT_EQ(message(c), "no error");
}
