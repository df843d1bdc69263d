#include "surgnav/sim/sim_scenario.h"

#include <algorithm>
#include <sstream>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "surgnav/core/errors.h"
#include "surgnav/core/point_set.h"
#include "surgnav/core/rotation.h"

namespace surgnav::sim {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;

/// Quintic smoothstep on [0, 1] (zero first and second derivative at both ends).
double smooth(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (u * (6.0 * u - 15.0) + 10.0);
}

/// 16 u^2 (1 - u)^2: 0 with zero slope at both ends, 1 at u = 1/2.
double bump(double u) {
  u = std::clamp(u, 0.0, 1.0);
  const double v = u * (1.0 - u);
  return 16.0 * v * v;
}

void requireNonNegative(double v, const char* what, bool allow_zero = true) {
  if (!std::isfinite(v) || v < 0.0 || (!allow_zero && v == 0.0)) {
    std::ostringstream s;
    s << "sim scenario: " << what << " must be finite and " << (allow_zero ? ">= 0" : "> 0") << ", got " << v;
    throw InvalidInputError(s.str());
  }
}

/// The rotation whose columns are the images of the body axes: R = [x y z].
Mat3 fromColumns(const Vec3& x, const Vec3& y, const Vec3& z) {
  Mat3 R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  return R;
}

}  // namespace

const char* frameName(SimBody body) {
  switch (body) {
    case SimBody::PatientRef:
      return "patient_ref";
    case SimBody::Pointer:
      return "pointer";
    case SimBody::UsProbe:
      return "us_probe";
    case SimBody::PatientRef2:
      return "patient_ref2";
  }
  return "?";
}

bool bodyFromFrameName(const std::string& frame, SimBody& body) {
  for (int i = 0; i < kSimBodyCount; ++i) {
    if (frame == frameName(static_cast<SimBody>(i))) {
      body = static_cast<SimBody>(i);
      return true;
    }
  }
  return false;
}

std::vector<Vec3> SimScenarioConfig::defaultFiducialsRef() {
  // Around (-0.04, 0, -0.12) in patient_ref, behind the reference as the camera sees it (the patient lies
  // along -x of the reference); x varies by 6 cm, so the set is far from coplanar.
  return {Vec3(-0.040, 0.050, -0.080), Vec3(-0.020, -0.050, -0.090), Vec3(-0.070, 0.040, -0.170),
          Vec3(-0.030, -0.045, -0.170), Vec3(-0.010, 0.000, -0.125), Vec3(-0.060, 0.010, -0.065)};
}

RigidPose SimScenarioConfig::defaultPatientRef2Pose() {
  // The first reference's marker plane is its y-z plane (normal +x towards the camera); the second sits beside it
  // on the patient, turned by 0.2 rad about that normal so the two are not parallel copies.
  RigidPose T;
  T.R = expSO3(0.2 * Vec3::UnitX());
  T.t = Vec3(-0.005, -0.09, 0.01);
  return T;
}

void SimScenarioConfig::validate() const {
  requireNonNegative(start_duration, "start_duration");
  requireNonNegative(pivot_duration, "pivot_duration", false);
  requireNonNegative(pivot_cone_half_angle, "pivot_cone_half_angle");
  if (pivot_cone_half_angle > 80.0 * M_PI / 180.0) {
    throw InvalidInputError("sim scenario: pivot_cone_half_angle must be <= 80 deg");
  }
  requireNonNegative(pivot_revolutions, "pivot_revolutions");
  requireNonNegative(pivot_ramp, "pivot_ramp");
  if (2.0 * pivot_ramp > pivot_duration) {
    throw InvalidInputError("sim scenario: pivot_ramp must be at most half of pivot_duration");
  }
  requireNonNegative(transfer_duration, "transfer_duration", false);
  requireNonNegative(transfer_lift, "transfer_lift");
  requireNonNegative(rest_duration, "rest_duration", false);
  requireNonNegative(trace_duration, "trace_duration", false);
  requireNonNegative(breathing_amplitude, "breathing_amplitude");
  requireNonNegative(breathing_frequency, "breathing_frequency");
  requireNonNegative(breathing_rotation, "breathing_rotation");
  requireNonNegative(breath_hold_ramp, "breath_hold_ramp");
  requireNonNegative(occlusion_margin, "occlusion_margin");
  if (fiducials_ref.size() < 3) {
    throw InvalidInputError("sim scenario: at least 3 fiducials needed, got " + std::to_string(fiducials_ref.size()));
  }
  for (std::size_t k = 0; k < fiducials_ref.size(); ++k) {
    if (!fiducials_ref[k].allFinite()) {
      throw InvalidInputError("sim scenario: fiducial " + std::to_string(k) + " is not finite");
    }
  }
  if (!divot_ref.allFinite()) throw InvalidInputError("sim scenario: divot_ref is not finite");
  if (!T_patient_ref2.t.allFinite() || !T_patient_ref2.R.allFinite() ||
      (T_patient_ref2.R.transpose() * T_patient_ref2.R - Mat3::Identity()).norm() > 1e-9 ||
      T_patient_ref2.R.determinant() < 0.0) {
    throw InvalidInputError("sim scenario: T_patient_ref2 must be finite with a rotation matrix");
  }
  requireNonNegative(landmark_rest_duration, "landmark_rest_duration");
  if (!landmark_ref.allFinite()) throw InvalidInputError("sim scenario: landmark_ref is not finite");
  if (std::isnan(bump_time) || std::isinf(bump_time)) {
    throw InvalidInputError("sim scenario: bump_time must be finite (< 0 = no bump)");
  }
  requireNonNegative(bump_duration, "bump_duration");
  requireNonNegative(bump_translation, "bump_translation");
  requireNonNegative(bump_rotation, "bump_rotation");
  if (bump_rotation >= M_PI) throw InvalidInputError("sim scenario: bump_rotation must be < pi rad");
  if (bump_translation > 0.0 && !(bump_direction.allFinite() && bump_direction.norm() > 0.0)) {
    throw InvalidInputError("sim scenario: bump_direction must be finite and non-zero");
  }
  if (bump_rotation > 0.0 && !(bump_axis.allFinite() && bump_axis.norm() > 0.0)) {
    throw InvalidInputError("sim scenario: bump_axis must be finite and non-zero");
  }
  for (int b = 0; b < kSimBodyCount; ++b) {
    if (occlusion_count[b] < 0) throw InvalidInputError("sim scenario: negative occlusion_count");
    if (occlusion_count[b] > 0) {
      requireNonNegative(occlusion_duration[b], "occlusion_duration", false);
    }
  }
}

SimScenario::SimScenario(const SimScenarioConfig& config) : config_(config) {
  config_.validate();
  if (config_.bump_translation > 0.0) config_.bump_direction.normalize();
  if (config_.bump_rotation > 0.0) config_.bump_axis.normalize();
  const SimScenarioConfig& c = config_;

  // ----- geometry -----
  // Patient reference: its x axis (the marker plane's normal) towards the camera (tracker +z), its z axis up
  // (tracker +y), slightly tilted; 1.4 m in front of the camera (NDI convention: volume along -z).
  const Mat3 R_base = fromColumns(Vec3::UnitZ(), Vec3::UnitX(), Vec3::UnitY());
  T_tracker_ref0_.R = matrixFromRpy(0.15, -0.10, 0.05) * R_base;
  T_tracker_ref0_.t = Vec3(0.03, -0.05, -1.40);
  breathing_direction_ = Vec3(0.1, 0.9, 0.4).normalized();  // tracker frame, mostly vertical
  breathing_axis_ = Vec3(0.0, 1.0, 0.3).normalized();       // patient_ref frame

  // Pointer outside the pivot: shaft (+z, tip at -z) 30 deg from the reference's z towards the camera (+x),
  // marker plane normal (+x) facing the camera.
  const double a = 30.0 * M_PI / 180.0;
  const Vec3 z(std::sin(a), 0.0, std::cos(a));
  const Vec3 x(std::cos(a), 0.0, -std::sin(a));
  R_pointer_neutral_ = fromColumns(x, z.cross(x), z);

  trace_center_ = Vec3(-0.04, 0.0, -0.12);

  // Ground-truth registration: the CT frame in the patient reference.
  T_ref_ct_.R = matrixFromRpy(0.35, -0.25, 1.10);
  T_ref_ct_.t = Vec3(-0.12, 0.09, -0.20);
  const RigidPose T_ct_ref = T_ref_ct_.inverse();
  fiducials_ct_.reserve(c.fiducials_ref.size());
  for (const Vec3& f : c.fiducials_ref) fiducials_ct_.push_back(T_ct_ref * f);

  buildTimeline();

  // ----- occlusions (deterministic from the seed) -----
  std::mt19937 rng(c.seed);
  const SimPhase& trace = findPhase(SimPhaseKind::Trace);
  for (int b = 0; b < kSimBodyCount; ++b) {
    const SimBody body = static_cast<SimBody>(b);
    const double duration = c.occlusion_duration[b];
    double lo, hi;  // allowed window for [start, end)
    if (body == SimBody::UsProbe) {
      lo = c.start_duration + c.occlusion_margin;
      hi = total_ - c.occlusion_margin;
    } else {
      lo = trace.start + c.occlusion_margin;
      hi = trace.end - c.occlusion_margin;
    }
    for (int n = 0; n < c.occlusion_count[b]; ++n) {
      if (hi - lo < duration) {
        throw InvalidInputError(std::string("sim scenario: no room for the occlusions of ") + frameName(body));
      }
      std::uniform_real_distribution<double> start_dist(lo, hi - duration);
      bool placed = false;
      for (int attempt = 0; attempt < 10000 && !placed; ++attempt) {
        const double s = start_dist(rng);
        bool clash = false;
        for (const SimOcclusion& o : occlusions_) {
          const bool pointer_chain = body != SimBody::UsProbe && o.body != SimBody::UsProbe;
          if (o.body != body && !pointer_chain) continue;  // the probe's episodes may overlap the others
          if (s < o.end + c.occlusion_margin && o.start < s + duration + c.occlusion_margin) clash = true;
        }
        if (!clash) {
          occlusions_.push_back(SimOcclusion{body, s, s + duration});
          placed = true;
        }
      }
      if (!placed) {
        throw InvalidInputError(std::string("sim scenario: cannot place the occlusions of ") + frameName(body) +
                                " without overlap");
      }
    }
  }
  std::sort(occlusions_.begin(), occlusions_.end(),
            [](const SimOcclusion& l, const SimOcclusion& r) { return l.start < r.start; });
}

void SimScenario::buildTimeline() {
  const SimScenarioConfig& c = config_;
  double t = 0.0;
  auto add = [&](SimPhaseKind kind, int index, double duration, const std::string& name) -> SimPhase* {
    if (duration <= 0.0) return nullptr;
    SimPhase p;
    p.kind = kind;
    p.fiducial = index;
    p.start = t;
    p.end = t + duration;
    p.name = name;
    phases_.push_back(p);
    t = p.end;
    return &phases_.back();
  };
  // Each transfer starts where the tip was left and ends where the next phase needs it.
  Vec3 tip = c.divot_ref;
  double wobble = 0.0;
  auto transfer = [&](int fiducial, const Vec3& to) {
    if (SimPhase* p = add(SimPhaseKind::Transfer, fiducial, c.transfer_duration, "transfer")) {
      p->from = tip;
      p->to = to;
      p->from_wobble = wobble;
    }
    tip = to;
    wobble = 0.0;
  };
  const bool rests = c.landmark_rest_duration > 0.0;
  add(SimPhaseKind::Start, -1, c.start_duration, "start");
  add(SimPhaseKind::Pivot, -1, c.pivot_duration, "pivot");
  for (std::size_t k = 0; k < c.fiducials_ref.size(); ++k) {
    transfer(static_cast<int>(k), c.fiducials_ref[k]);
    add(SimPhaseKind::Fiducial, static_cast<int>(k), c.rest_duration, "fiducial " + std::to_string(k));
  }
  if (rests) {
    transfer(-1, c.landmark_ref);
    add(SimPhaseKind::Landmark, 0, c.landmark_rest_duration, "landmark 0");
  }
  transfer(-1, tracePoint(0.0));
  add(SimPhaseKind::Trace, -1, c.trace_duration, "trace");
  if (rests) {
    tip = tracePoint(c.trace_duration);
    wobble = traceWobble(c.trace_duration);
    transfer(-1, c.landmark_ref);
    add(SimPhaseKind::Landmark, 1, c.landmark_rest_duration, "landmark 1");
  }
  total_ = t;
}

int SimScenario::phaseIndexAt(double t) const {
  const int n = static_cast<int>(phases_.size());
  for (int i = 0; i < n; ++i) {
    if (t < phases_[i].end) return i;
  }
  return n - 1;
}

const SimPhase& SimScenario::findPhase(SimPhaseKind kind, int fiducial) const {
  for (const SimPhase& p : phases_) {
    const bool indexed = kind == SimPhaseKind::Fiducial || kind == SimPhaseKind::Landmark;
    if (p.kind == kind && (!indexed || p.fiducial == fiducial)) return p;
  }
  throw InvalidInputError("sim scenario: no such phase");
}

double SimScenario::breathingEnvelope(double t) const {
  const SimScenarioConfig& c = config_;
  if (!c.hold_breath_during_pivot) return 1.0;
  const SimPhase& pivot = findPhase(SimPhaseKind::Pivot);
  const double r = c.breath_hold_ramp;
  if (t <= pivot.start - r || t >= pivot.end + r) return 1.0;
  if (t >= pivot.start && t <= pivot.end) return 0.0;
  if (t < pivot.start) return 1.0 - smooth((t - (pivot.start - r)) / r);
  return smooth((t - pivot.end) / r);
}

RigidPose SimScenario::patientPose(double t) const {
  const SimScenarioConfig& c = config_;
  const double s = breathingEnvelope(t) * std::sin(kTwoPi * c.breathing_frequency * t);
  RigidPose T = T_tracker_ref0_;
  T.R = T.R * expSO3(c.breathing_rotation * s * breathing_axis_);
  T.t += c.breathing_amplitude * s * breathing_direction_;
  return T;
}

RigidPose SimScenario::patientRefPose(double t) const {
  if (!(config_.bumpEnabled() && t >= config_.bump_time)) return patientPose(t);
  return patientPose(t) * bumpDisplacement(t);
}

RigidPose SimScenario::bumpDisplacement(double elapsed) const {
  const SimScenarioConfig& c = config_;
  RigidPose B;
  if (!(c.bumpEnabled() && elapsed >= c.bump_time)) return B;
  const double a = c.bump_duration > 0.0 ? smooth((elapsed - c.bump_time) / c.bump_duration) : 1.0;
  if (c.bump_rotation > 0.0) B.R = expSO3(a * c.bump_rotation * c.bump_axis);
  if (c.bump_translation > 0.0) B.t = a * c.bump_translation * c.bump_direction;
  return B;
}

Vec6 SimScenario::bumpRelationChange() const {
  const RigidPose& before = config_.T_patient_ref2;
  const RigidPose after = bumpDisplacement(config_.bump_time + config_.bump_duration).inverse() * before;
  Vec6 z;
  z << after.t - before.t, logSO3(after.R * before.R.transpose());
  return z;
}

Vec3 SimScenario::landmarkCt() const { return T_ref_ct_.R.transpose() * (config_.landmark_ref - T_ref_ct_.t); }

double SimScenario::traceWobble(double s) const {
  const double sp = s < 1.0 ? 0.5 * s * s : s - 0.5;  // the time warp of tracePoint()
  return 5.0 * M_PI / 180.0 * std::sin(kTwoPi * 0.15 * sp);
}

Vec3 SimScenario::tracePoint(double s) const {
  // Time warp: starts at rest (s' = s^2 / 2 over the first second), then s' = s - 1/2.
  const double sp = s < 1.0 ? 0.5 * s * s : s - 0.5;
  const double w = kTwoPi / 12.0;
  return trace_center_ + Vec3(0.005 * std::sin(3.0 * w * sp), 0.04 * std::sin(w * sp), 0.03 * std::sin(2.0 * w * sp));
}

RigidPose SimScenario::pointerPoseInRef(double t) const {
  const SimScenarioConfig& c = config_;
  t = std::clamp(t, 0.0, total_);
  const SimPhase& p = phases_[phaseIndexAt(t)];
  Mat3 R = R_pointer_neutral_;
  Vec3 tip = config_.divot_ref;
  switch (p.kind) {
    case SimPhaseKind::Start:
      break;
    case SimPhaseKind::Pivot: {
      const double tau = t - p.start, T = p.end - p.start;
      double theta = c.pivot_cone_half_angle;
      if (c.pivot_ramp > 0.0) {
        theta *= smooth(tau / c.pivot_ramp) * smooth((T - tau) / c.pivot_ramp);
      }
      const double phi = kTwoPi * c.pivot_revolutions * tau / T;
      // Tool axis a = cos(theta) n + sin(theta) (cos(phi) u + sin(phi) v): the rotation Exp(theta w) with the
      // unit axis w = cos(phi) (n x u) + sin(phi) (n x v) takes n to a.
      const Vec3 u = R_pointer_neutral_.col(0), v = R_pointer_neutral_.col(1), n = R_pointer_neutral_.col(2);
      const Vec3 w = std::cos(phi) * n.cross(u) + std::sin(phi) * n.cross(v);
      R = expSO3(theta * w) * R_pointer_neutral_;
      break;
    }
    case SimPhaseKind::Transfer: {
      const double u = (t - p.start) / (p.end - p.start);
      tip = p.from + smooth(u) * (p.to - p.from) + c.transfer_lift * bump(u) * Vec3::UnitX();
      // Leaving the trace: the wobble decays with the move, so the orientation does not jump.
      if (p.from_wobble != 0.0) R = expSO3((1.0 - smooth(u)) * p.from_wobble * Vec3::UnitY()) * R_pointer_neutral_;
      break;
    }
    case SimPhaseKind::Fiducial:
      tip = c.fiducials_ref[p.fiducial];
      break;
    case SimPhaseKind::Landmark:
      tip = c.landmark_ref;
      break;
    case SimPhaseKind::Trace: {
      const double s = t - p.start;
      tip = tracePoint(s);
      R = expSO3(traceWobble(s) * Vec3::UnitY()) * R_pointer_neutral_;
      break;
    }
  }
  return RigidPose{R, tip - R * kPointerTipOffset};
}

RigidPose SimScenario::usProbePoseInRef(double t) const {
  // Probe on the patient beside the fiducials: marker plane normal (+z) towards the camera (reference +x),
  // sliding +-4 cm along the reference's z (20 s period) and rocking +-15 deg about its y (7 s period).
  const Mat3 R_base = fromColumns(Vec3::UnitY(), Vec3::UnitZ(), Vec3::UnitX());
  const double slide = 0.04 * std::sin(kTwoPi * t / 20.0);
  const double tilt = 15.0 * M_PI / 180.0 * std::sin(kTwoPi * t / 7.0);
  RigidPose T;
  T.R = expSO3(tilt * Vec3::UnitY()) * R_base;
  T.t = Vec3(-0.03, 0.13, -0.11) + slide * Vec3::UnitZ();
  return T;
}

bool SimScenario::visible(SimBody body, double t) const {
  for (const SimOcclusion& o : occlusions_) {
    if (o.body == body && t >= o.start && t < o.end) return false;
  }
  return true;
}

SimTruth SimScenario::truth(double t) const {
  SimTruth out;
  truth(t, out);
  return out;
}

void SimScenario::truth(double t, double elapsed, SimTruth& out) const {
  t = std::clamp(t, 0.0, total_);
  out.time = t;
  out.phase = phaseIndexAt(t);
  const RigidPose T_tracker_patient = patientPose(t);
  const RigidPose T_patient_pointer = pointerPoseInRef(t);
  const Vec3 tip_patient = T_patient_pointer * kPointerTipOffset;
  const bool bumped = config_.bumpEnabled() && elapsed >= config_.bump_time;
  const RigidPose B = bumpDisplacement(elapsed);
  out.T_tracker_body[static_cast<int>(SimBody::PatientRef)] = bumped ? T_tracker_patient * B : T_tracker_patient;
  out.T_tracker_body[static_cast<int>(SimBody::Pointer)] = T_tracker_patient * T_patient_pointer;
  out.T_tracker_body[static_cast<int>(SimBody::UsProbe)] = T_tracker_patient * usProbePoseInRef(t);
  out.T_tracker_body[static_cast<int>(SimBody::PatientRef2)] = T_tracker_patient * config_.T_patient_ref2;
  for (int b = 0; b < kSimBodyCount; ++b) out.visible[b] = visible(static_cast<SimBody>(b), t);
  out.tip_tracker = T_tracker_patient * tip_patient;
  // Without a bump the patient frame is the reference's: no product, the figures stay bit for bit the same.
  if (bumped) {
    const RigidPose B_inv = B.inverse();
    out.T_patient_ref_pointer = B_inv * T_patient_pointer;
    out.tip_ref = B_inv * tip_patient;
    out.T_patient_ref_ref2 = B_inv * config_.T_patient_ref2;
  } else {
    out.T_patient_ref_pointer = T_patient_pointer;
    out.tip_ref = tip_patient;
    out.T_patient_ref_ref2 = config_.T_patient_ref2;
  }
  out.tip_ct = T_ref_ct_.R.transpose() * (tip_patient - T_ref_ct_.t);
}

// ----- MarkerPoseSimulator -----

MarkerPoseSimulator::MarkerPoseSimulator(const std::vector<Vec3>& markers_body, double fle_rms)
    : MarkerPoseSimulator(markers_body,
                          std::vector<Mat3>(markers_body.size(), (fle_rms * fle_rms / 3.0) * Mat3::Identity())) {
  if (!std::isfinite(fle_rms) || fle_rms < 0.0) {
    throw InvalidInputError("marker pose simulator: fle_rms must be finite and >= 0");
  }
}

MarkerPoseSimulator::MarkerPoseSimulator(const std::vector<Vec3>& markers_body,
                                         const std::vector<Mat3>& marker_covariances_tracker)
    : markers_(markers_body) {
  if (markers_.size() < 3) throw DegenerateInputError("marker pose simulator: at least 3 markers needed");
  if (marker_covariances_tracker.size() != markers_.size()) {
    throw InvalidInputError("marker pose simulator: " + std::to_string(marker_covariances_tracker.size()) +
                            " marker covariances for " + std::to_string(markers_.size()) + " markers");
  }
  for (const Vec3& b : markers_) {
    if (!b.allFinite()) throw InvalidInputError("marker pose simulator: marker not finite");
    centroid_ += b;
  }
  centroid_ /= static_cast<double>(markers_.size());
  for (const Vec3& b : markers_) centred_.push_back(b - centroid_);
  checkNotDegenerate(principalLayout(markers_), "marker pose simulator: markers", 1e-4);
  for (std::size_t k = 0; k < markers_.size(); ++k) {
    const Mat3& C = marker_covariances_tracker[k];
    if (!C.allFinite() || (C - C.transpose()).cwiseAbs().maxCoeff() > 1e-12 * std::max(1.0, C.cwiseAbs().maxCoeff())) {
      throw InvalidInputError("marker pose simulator: marker covariance " + std::to_string(k) +
                              " not finite or not symmetric");
    }
    // Eigen decomposition: robust for a zero or semi-definite covariance, where Cholesky fails.
    Eigen::SelfAdjointEigenSolver<Mat3> eig(C);
    if (eig.eigenvalues().minCoeff() < -1e-15) {
      throw InvalidInputError("marker pose simulator: marker covariance " + std::to_string(k) + " not PSD");
    }
    chol_.push_back(eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal());
  }
}

namespace {

/// Arun SVD fit from the centred body points c_k, the body centroid and the sums of the measured points:
/// H = sum c_k y_k^T (= sum c_k (y_k - y_mean)^T since sum c_k = 0).
RigidPose fitFromSums(const Mat3& H, const Vec3& body_centroid, const Vec3& y_mean) {
  RigidPose T;
  T.R = arunRotation(H);
  T.t = y_mean - T.R * body_centroid;
  return T;
}

}  // namespace

RigidPose MarkerPoseSimulator::measure(const RigidPose& T, std::mt19937& rng) const {
  std::normal_distribution<double> normal(0.0, 1.0);
  Mat3 H = Mat3::Zero();
  Vec3 sum = Vec3::Zero();
  for (std::size_t k = 0; k < markers_.size(); ++k) {
    Vec3 z;
    z(0) = normal(rng);
    z(1) = normal(rng);
    z(2) = normal(rng);
    const Vec3 y = T * markers_[k] + chol_[k] * z;
    H += centred_[k] * y.transpose();
    sum += y;
  }
  return fitFromSums(H, centroid_, sum / static_cast<double>(markers_.size()));
}

RigidPose MarkerPoseSimulator::fit(const std::vector<Vec3>& body_points, const std::vector<Vec3>& tracker_points) {
  if (body_points.size() != tracker_points.size() || body_points.size() < 3) {
    throw InvalidInputError("marker pose fit: need >= 3 paired points");
  }
  Vec3 cb = Vec3::Zero(), cy = Vec3::Zero();
  for (std::size_t k = 0; k < body_points.size(); ++k) {
    cb += body_points[k];
    cy += tracker_points[k];
  }
  cb /= static_cast<double>(body_points.size());
  cy /= static_cast<double>(body_points.size());
  Mat3 H = Mat3::Zero();
  for (std::size_t k = 0; k < body_points.size(); ++k) H += (body_points[k] - cb) * tracker_points[k].transpose();
  return fitFromSums(H, cb, cy);
}

}  // namespace surgnav::sim
