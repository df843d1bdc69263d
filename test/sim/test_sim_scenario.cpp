// Simulated tracker ground truth (sim_scenario.h): pivot, fiducial rests, continuity, occlusions, and the noise
// model against markerBodyErrorModel.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <cmath>
#include <random>

#include "surgnav/core/body_error_model.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/sim/sim_scenario.h"

using namespace surgnav;
using namespace surgnav::sim;

namespace {

constexpr double kDeg = M_PI / 180.0;

std::vector<double> sampleTimes(double a, double b, double dt) {
  std::vector<double> ts;
  for (double t = a; t < b; t += dt) ts.push_back(t);
  return ts;
}

// |L^-1 S L^-T - I| / sqrt(6) for C = L L^T: how far an empirical covariance S is from the model C.
double whitenedError(const Mat6& S, const Mat6& C) {
  const Eigen::LLT<Mat6> llt(C);
  const Mat6 Li = llt.matrixL().solve(Mat6::Identity());
  return (Li * S * Li.transpose() - Mat6::Identity()).norm() / std::sqrt(6.0);
}

double tipRms(const Mat3& R, const Vec3& t, const BodyErrorModel& m, const Vec3& tip) {
  return std::sqrt(bodyPoseWithCovariance(R, t, m).transformPoint(tip, Mat3::Zero()).covariance.trace());
}

}  // namespace

TEST(SimScenario, DefaultTimeline) {
  const SimScenario sc;
  EXPECT_NEAR(sc.totalDuration(), 100.0, 1e-9);
  const SimPhase& pivot = sc.findPhase(SimPhaseKind::Pivot);
  EXPECT_DOUBLE_EQ(pivot.start, 3.0);
  EXPECT_DOUBLE_EQ(pivot.end, 18.0);
  EXPECT_EQ(pivot.name, "pivot");
  ASSERT_EQ(sc.fiducialsRef().size(), 6u);
  for (int k = 0; k < 6; ++k) {
    const SimPhase& f = sc.findPhase(SimPhaseKind::Fiducial, k);
    EXPECT_NEAR(f.start, 19.5 + 4.5 * k, 1e-9);
    EXPECT_NEAR(f.end, 22.5 + 4.5 * k, 1e-9);
    EXPECT_EQ(f.name, "fiducial " + std::to_string(k));
  }
  const SimPhase& trace = sc.findPhase(SimPhaseKind::Trace);
  EXPECT_NEAR(trace.start, 46.5, 1e-9);
  EXPECT_NEAR(trace.end, 100.0, 1e-9);
  // Phases tile [0, total) without gaps.
  for (std::size_t i = 1; i < sc.phases().size(); ++i) {
    EXPECT_DOUBLE_EQ(sc.phases()[i].start, sc.phases()[i - 1].end);
  }
  EXPECT_EQ(sc.phaseAt(10.0).name, "pivot");
  EXPECT_EQ(sc.phaseAt(20.0).name, "fiducial 0");
  EXPECT_EQ(sc.phaseAt(18.5).name, "transfer");
  EXPECT_EQ(sc.phaseAt(99.99).name, "trace");
}

TEST(SimScenario, PivotKeepsTipInDivotWithSpread) {
  const SimScenario sc;
  const SimPhase& pivot = sc.findPhase(SimPhaseKind::Pivot);
  std::vector<Mat3> rotations;
  double max_tip_error = 0.0, max_tip_tracker_motion = 0.0;
  const Vec3 divot_tracker0 = sc.truth(pivot.start).tip_tracker;
  for (double t : sampleTimes(pivot.start, pivot.end, 1.0 / 120.0)) {
    const SimTruth g = sc.truth(t);
    ASSERT_EQ(g.phase, sc.phaseIndexAt(t));
    EXPECT_EQ(sc.phases()[g.phase].kind, SimPhaseKind::Pivot);
    max_tip_error = std::max(max_tip_error, (g.tip_ref - sc.divotRef()).norm());
    // Consistency of the tracker-frame pose with the reference-frame one.
    const Vec3 tip_tracker = g.pose(SimBody::Pointer) * kPointerTipOffset;
    EXPECT_LT((tip_tracker - g.tip_tracker).norm(), 1e-12);
    // Breath held: the divot is fixed in the tracker frame during the pivot.
    max_tip_tracker_motion = std::max(max_tip_tracker_motion, (g.tip_tracker - divot_tracker0).norm());
    rotations.push_back(g.pose(SimBody::Pointer).R);
    EXPECT_TRUE(g.isVisible(SimBody::Pointer));
  }
  EXPECT_LT(max_tip_error, 1e-9);
  EXPECT_LT(max_tip_tracker_motion, 1e-9);
  double spread = 0.0;
  for (std::size_t i = 0; i < rotations.size(); i += 3) {
    for (std::size_t j = i + 1; j < rotations.size(); j += 3) {
      spread = std::max(spread, rotationAngleBetween(rotations[i], rotations[j]));
    }
  }
  EXPECT_GE(spread, 20.0 * kDeg);
  EXPECT_NEAR(spread, 2.0 * sc.config().pivot_cone_half_angle, 1.0 * kDeg);
  // The tool axis really sweeps a cone: at mid-pivot the axis is tilted by the full half angle.
  const Mat3 R_mid = sc.pointerPoseInRef(0.5 * (pivot.start + pivot.end)).R;
  EXPECT_NEAR(std::acos(std::clamp(R_mid.col(2).dot(sc.pointerNeutralRotation().col(2)), -1.0, 1.0)),
              sc.config().pivot_cone_half_angle, 1e-9);
}

TEST(SimScenario, FiducialRestsAreExactAndStill) {
  const SimScenario sc;
  for (int k = 0; k < static_cast<int>(sc.fiducialsRef().size()); ++k) {
    const SimPhase& f = sc.findPhase(SimPhaseKind::Fiducial, k);
    const RigidPose first = sc.pointerPoseInRef(f.start);
    for (double t : sampleTimes(f.start, f.end, 1.0 / 60.0)) {
      const SimTruth g = sc.truth(t);
      EXPECT_LT((g.tip_ref - sc.fiducialsRef()[k]).norm(), 1e-12) << "fiducial " << k << " t " << t;
      EXPECT_LT((g.tip_ct - sc.fiducialsCt()[k]).norm(), 1e-12);
      EXPECT_LT((g.T_patient_ref_pointer.t - first.t).norm(), 1e-12);
      EXPECT_LT((g.T_patient_ref_pointer.R - first.R).norm(), 1e-12);
      EXPECT_TRUE(g.isVisible(SimBody::Pointer));
      EXPECT_TRUE(g.isVisible(SimBody::PatientRef));
    }
  }
}

TEST(SimScenario, GroundTruthRegistrationIsConsistent) {
  const SimScenario sc;
  const RigidPose& T = sc.T_patient_ref_ct();
  EXPECT_GT(logSO3(T.R).norm(), 0.5);  // non-trivial
  EXPECT_GT(T.t.norm(), 0.1);
  ASSERT_EQ(sc.fiducialsCt().size(), sc.fiducialsRef().size());
  for (std::size_t k = 0; k < sc.fiducialsCt().size(); ++k) {
    EXPECT_LT((T * sc.fiducialsCt()[k] - sc.fiducialsRef()[k]).norm(), 1e-12);
  }
  // Non-coplanar, ~0.1 m spread.
  Vec3 c = Vec3::Zero();
  for (const Vec3& f : sc.fiducialsRef()) c += f;
  c /= static_cast<double>(sc.fiducialsRef().size());
  Mat3 S = Mat3::Zero();
  for (const Vec3& f : sc.fiducialsRef()) S += (f - c) * (f - c).transpose();
  Eigen::SelfAdjointEigenSolver<Mat3> eig(S / static_cast<double>(sc.fiducialsRef().size()));
  EXPECT_GT(std::sqrt(eig.eigenvalues()(0)), 0.01);
  EXPECT_GT(std::sqrt(eig.eigenvalues()(2)), 0.03);
  // A fit of the fiducials recovers the transform.
  const RigidPose fitted = MarkerPoseSimulator::fit(sc.fiducialsCt(), sc.fiducialsRef());
  EXPECT_LT((fitted.R - T.R).norm(), 1e-12);
  EXPECT_LT((fitted.t - T.t).norm(), 1e-12);
}

TEST(SimScenario, MotionIsContinuous) {
  // No jumps at the phase boundaries: at 1 kHz the tip moves < 1 mm and the bodies turn < 0.5 deg per sample.
  const SimScenario sc;
  SimTruth prev = sc.truth(0.0), g;
  for (double t : sampleTimes(0.001, sc.totalDuration(), 0.001)) {
    sc.truth(t, g);
    ASSERT_LT((g.tip_tracker - prev.tip_tracker).norm(), 1e-3) << "t " << t;
    for (int b = 0; b < kSimBodyCount; ++b) {
      ASSERT_LT((g.T_tracker_body[b].t - prev.T_tracker_body[b].t).norm(), 1e-3) << frameName(SimBody(b));
      ASSERT_LT(rotationAngleBetween(g.T_tracker_body[b].R, prev.T_tracker_body[b].R), 0.5 * kDeg);
    }
    prev = g;
  }
}

TEST(SimScenario, BreathingAmplitudeAndPlacement) {
  const SimScenario sc;
  const Vec3 p0 = sc.patientRefPose(0.0).t;
  EXPECT_NEAR(p0.z(), -1.40, 0.01);
  double max_dev = 0.0;
  for (double t : sampleTimes(20.0, 40.0, 0.01)) max_dev = std::max(max_dev, (sc.patientRefPose(t).t - p0).norm());
  EXPECT_GT(max_dev, 1.0e-3);
  EXPECT_LT(max_dev, 2.0e-3);
}

TEST(SimScenario, TracePhaseMoves) {
  const SimScenario sc;
  const SimPhase& trace = sc.findPhase(SimPhaseKind::Trace);
  double max_dist = 0.0;
  const Vec3 start = sc.truth(trace.start).tip_ref;
  for (double t : sampleTimes(trace.start, trace.end, 0.05)) max_dist = std::max(max_dist, (sc.truth(t).tip_ref - start).norm());
  EXPECT_GT(max_dist, 0.03);
}

TEST(SimScenario, OcclusionScheduleDeterministicFromSeed) {
  SimScenarioConfig c;
  c.seed = 7;
  const SimScenario a(c), b(c);
  ASSERT_EQ(a.occlusions().size(), 4u);
  ASSERT_EQ(a.occlusions().size(), b.occlusions().size());
  for (std::size_t i = 0; i < a.occlusions().size(); ++i) {
    EXPECT_EQ(a.occlusions()[i].body, b.occlusions()[i].body);
    EXPECT_EQ(a.occlusions()[i].start, b.occlusions()[i].start);
    EXPECT_EQ(a.occlusions()[i].end, b.occlusions()[i].end);
  }
  c.seed = 8;
  const SimScenario other(c);
  bool differs = false;
  for (std::size_t i = 0; i < a.occlusions().size(); ++i) differs |= a.occlusions()[i].start != other.occlusions()[i].start;
  EXPECT_TRUE(differs);

  // Placement rules, over several seeds: pointer 2 x 0.5 s and patient_ref 1 x 0.3 s inside the trace phase
  // (never in the pivot or a fiducial rest), not overlapping each other; the visibility follows the schedule.
  for (unsigned seed = 1; seed <= 20; ++seed) {
    c.seed = seed;
    const SimScenario sc(c);
    const SimPhase& trace = sc.findPhase(SimPhaseKind::Trace);
    int pointer = 0, ref = 0, probe = 0;
    for (const SimOcclusion& o : sc.occlusions()) {
      if (o.body == SimBody::Pointer) {
        ++pointer;
        EXPECT_NEAR(o.end - o.start, 0.5, 1e-12);
      } else if (o.body == SimBody::PatientRef) {
        ++ref;
        EXPECT_NEAR(o.end - o.start, 0.3, 1e-12);
      } else {
        ++probe;
        EXPECT_NEAR(o.end - o.start, 1.0, 1e-12);
      }
      if (o.body != SimBody::UsProbe) {
        EXPECT_GE(o.start, trace.start);
        EXPECT_LE(o.end, trace.end);
        for (const SimOcclusion& p : sc.occlusions()) {
          if (&p == &o || p.body == SimBody::UsProbe) continue;
          EXPECT_TRUE(p.end <= o.start || o.end <= p.start) << "seed " << seed;
        }
      }
      EXPECT_FALSE(sc.visible(o.body, 0.5 * (o.start + o.end)));
      EXPECT_FALSE(sc.truth(o.start + 1e-6).isVisible(o.body));
      EXPECT_TRUE(sc.visible(o.body, o.end + 1e-6) || o.body == SimBody::UsProbe);
    }
    EXPECT_EQ(pointer, 2);
    EXPECT_EQ(ref, 1);
    EXPECT_EQ(probe, 1);
    // Nothing occluded during the pivot and the fiducial rests.
    for (const SimPhase& p : sc.phases()) {
      if (p.kind != SimPhaseKind::Pivot && p.kind != SimPhaseKind::Fiducial) continue;
      for (double t : sampleTimes(p.start, p.end, 0.01)) {
        EXPECT_TRUE(sc.visible(SimBody::Pointer, t));
        EXPECT_TRUE(sc.visible(SimBody::PatientRef, t));
      }
    }
  }
}

TEST(SimScenario, RejectsBadConfig) {
  SimScenarioConfig c;
  c.pivot_duration = -1.0;
  EXPECT_THROW(SimScenario{c}, InvalidInputError);
  c = SimScenarioConfig();
  c.fiducials_ref.resize(2);
  EXPECT_THROW(SimScenario{c}, InvalidInputError);
  c = SimScenarioConfig();
  c.occlusion_count[1] = 100;
  EXPECT_THROW(SimScenario{c}, InvalidInputError);
}

// ----- noise: the fitted pose error covariance matches the first-order model -----

namespace {

/// Empirical covariance of eta = [alpha; eps] (T_true = T_est dT(eta), body frame) over n noisy fits.
Mat6 empiricalCovariance(const MarkerPoseSimulator& sim, const RigidPose& T_true, int n, std::mt19937& rng,
                         Vec6* mean_out = nullptr) {
  Mat6 S = Mat6::Zero();
  Vec6 mean = Vec6::Zero();
  std::vector<Vec6> etas;
  etas.reserve(n);
  for (int i = 0; i < n; ++i) {
    const RigidPose T_est = sim.measure(T_true, rng);
    Vec6 eta;
    eta.head<3>() = logSO3(T_est.R.transpose() * T_true.R);
    eta.tail<3>() = T_est.R.transpose() * (T_true.t - T_est.t);
    etas.push_back(eta);
    mean += eta;
  }
  mean /= n;
  for (const Vec6& e : etas) S += (e - mean) * (e - mean).transpose();
  if (mean_out) *mean_out = mean;
  return S / (n - 1);
}

void expectCovarianceMatches(const Mat6& emp, const Mat6& model, double rel_tol) {
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(emp(i, i) / model(i, i), 1.0, rel_tol) << "diagonal " << i;
    for (int j = 0; j < 6; ++j) {
      // Off-diagonal entries relative to the geometric mean of the variances (correlation error).
      EXPECT_NEAR((emp(i, j) - model(i, j)) / std::sqrt(model(i, i) * model(j, j)), 0.0, rel_tol)
          << "entry " << i << "," << j;
    }
  }
}

}  // namespace

TEST(SimMarkerNoise, FittedPoseCovarianceMatchesBodyErrorModel) {
  const SceneConfig scene = loadSceneConfigFile(std::string(SURGNAV_SOURCE_DIR) + "/config/default_scene.yaml");
  const SimScenario sc;
  const SimTruth g = sc.truth(10.0);
  std::mt19937 rng(1);
  for (const TrackedBodyConfig& body : scene.tracked_bodies) {
    SimBody b;
    ASSERT_TRUE(bodyFromFrameName(body.frame, b)) << body.frame;
    ASSERT_EQ(body.error_model.type, BodyErrorModelType::Markers);
    const MarkerPoseSimulator sim(body.error_model.markers, body.error_model.fle_rms);
    const BodyErrorModel model = markerBodyErrorModel(body.error_model.markers, body.error_model.fle_rms);
    Vec6 mean;
    const Mat6 emp = empiricalCovariance(sim, g.pose(b), 40000, rng, &mean);
    SCOPED_TRACE(body.frame);
    expectCovarianceMatches(emp, model.covariance, 0.10);
    // Unbiased to well within the noise.
    for (int i = 0; i < 6; ++i) EXPECT_LT(std::abs(mean(i)), 0.05 * std::sqrt(model.covariance(i, i)));
    // The scene's per-marker covariances (isotropic here) give the same noise model.
    const MarkerPoseSimulator sim_cov(body.error_model.markers, body.error_model.marker_covariances);
    expectCovarianceMatches(empiricalCovariance(sim_cov, g.pose(b), 20000, rng), model.covariance, 0.10);
  }
}

TEST(SimMarkerNoise, DeterministicForSeedAndExactWithoutNoise) {
  const std::vector<Vec3> markers{Vec3(0, 0, 0), Vec3(0, 0, 0.05), Vec3(0, 0.025, 0.1), Vec3(0, -0.025, 0.135)};
  const SimScenario sc;
  const RigidPose T = sc.truth(30.0).pose(SimBody::Pointer);
  const MarkerPoseSimulator sim(markers, 0.25e-3);
  std::mt19937 a(42), b(42);
  for (int i = 0; i < 10; ++i) {
    const RigidPose pa = sim.measure(T, a), pb = sim.measure(T, b);
    EXPECT_EQ(pa.t, pb.t);
    EXPECT_EQ(pa.R, pb.R);
    EXPECT_GT((pa.t - T.t).norm(), 0.0);
    EXPECT_LT((pa.t - T.t).norm(), 3e-3);
  }
  const MarkerPoseSimulator exact(markers, 0.0);
  const RigidPose p = exact.measure(T, a);
  EXPECT_LT((p.t - T.t).norm(), 1e-12);
  EXPECT_LT((p.R - T.R).norm(), 1e-12);
  EXPECT_THROW(MarkerPoseSimulator({Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(0, 0, 2)}, 1e-3), DegenerateInputError);
}

TEST(SimScenario, MarkerSimulatorFitMatchesTheDefaultBodyModel) {
  // The simulated tracker (MarkerPoseSimulator, unweighted SVD) with the anisotropic pointer FLE: its pose
  // error is the default (SVD sandwich) model's, not the ML one's.
  const std::vector<Vec3> b = {Vec3(0, 0, 0), Vec3(0, 0, 0.05), Vec3(0, 0.025, 0.1), Vec3(0, -0.025, 0.135)};
  const Vec3 sd(0.1e-3, 0.1e-3, 0.3e-3), tip(0, 0, -0.16);
  const std::vector<Mat3> C(b.size(), Mat3(sd.cwiseAbs2().asDiagonal()));
  const MarkerPoseSimulator simulator(b, C);
  const RigidPose T{rodrigues(Vec3::UnitY(), 71.0 * M_PI / 180) * rodrigues(Vec3::UnitZ(), 19.0 * M_PI / 180),
                       Vec3(0.05, -0.02, -1.1)};
  std::mt19937 rng(24);
  const int K = 20000;
  Mat6 S = Mat6::Zero();
  double ss = 0;
  for (int k = 0; k < K; ++k) {
    const RigidPose Te = simulator.measure(T, rng);
    Vec6 eta;
    eta << logSO3(Te.R.transpose() * T.R), Te.R.transpose() * (T.t - Te.t);
    S += eta * eta.transpose();
    ss += (Te * tip - T * tip).squaredNorm();
  }
  S /= K;
  const BodyErrorModel svd = markerBodyErrorModel(b, C, T.R);
  const BodyErrorModel ml = markerBodyErrorModel(b, C, T.R, BodyFitType::MaximumLikelihood);
  const double rms_sim = std::sqrt(ss / K), rms_svd = tipRms(T.R, T.t, svd, tip), rms_ml = tipRms(T.R, T.t, ml, tip);
  std::printf("[ MC BODY] simulator: tip RMS simulated %.4f mm, default model %.4f mm, ML model %.4f mm; whitened "
              "|dC| default %.4f, ML %.4f\n", rms_sim * 1e3, rms_svd * 1e3, rms_ml * 1e3,
              whitenedError(S, svd.covariance), whitenedError(S, ml.covariance));
  EXPECT_NEAR(rms_svd / rms_sim, 1.0, 0.03);
  EXPECT_LT(whitenedError(S, svd.covariance), 0.04);
  EXPECT_GT(whitenedError(S, ml.covariance), 0.15);
}
