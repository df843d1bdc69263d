// Scripted ground truth of the simulated optical tracker (ROS-free; the ROS node is src/surgnav_sim_tracker.cpp).
//
// Frames (default scene, doc/conventions.md section 1): tracker, patient_ref, pointer, pointer_tip, us_probe, ct;
// the consistency scene adds patient_ref2 (config/consistency_scene.yaml).
// The tracker frame follows the NDI Polaris convention: the measurement volume lies along -z, so the patient
// reference sits about 1.4 m in front of the camera at z ~ -1.4 m. Every body's marker plane faces the camera.
//
// Everything the pointer and the probe do is scripted in the PATIENT frame (the anatomy: CT, fiducials, landmark)
// and composed with its breathing motion: T_tracker_pointer(t) = T_tracker_patient(t) * T_patient_pointer(t). The
// patient reference is clamped to the patient: T_tracker_patient_ref(t) = T_tracker_patient(t) * B(t), with B the
// scripted bump below (identity without one), so until a bump the patient frame IS the patient_ref frame and the
// "_ref" names below (fiducials_ref, divot_ref, pointerPoseInRef) are in it. The second reference patient_ref2 is
// clamped to the patient a few cm from the first: T_tracker_patient_ref2(t) = T_tracker_patient(t) * T_patient_ref2.
//
// Timeline at the defaults (SimScenarioConfig), 100 s in all:
//   [  0,   3) "start"        pointer resting in the divot, upright (neutral orientation)
//   [  3,  18) "pivot"        tip in the divot, tool axis sweeping a 25 deg half-angle cone, 4 revolutions
//                             (the cone opens over the first and closes over the last pivot_ramp s)
//   then for k = 0 .. N-1 (N = 6 fiducials):
//   [18 + 4.5k, 19.5 + 4.5k) "transfer"     smooth (quintic) move of the tip, lifted 2 cm off the surface
//   [19.5 + 4.5k, 22.5 + 4.5k) "fiducial k" tip resting exactly on fiducial k (0-based index), pointer still
//   [ 45, 46.5) "transfer"    to the start of the trace
//   [46.5, 100) "trace"       tip tracing a Lissajous figure on the patient (+-4 cm x +-3 cm), small wobble
// With landmark_rest_duration = L > 0 (verification rests, off by default) the pointer also rests on the
// landmark (landmark_ref, a point that is not a fiducial) before the trace and after it:
//   ... "fiducial 5", "transfer", "landmark 0" (L s), "transfer", "trace", "transfer", "landmark 1" (L s).
// The ultrasound probe sweeps slowly back and forth (+-4 cm, 20 s period) with a +-15 deg rocking tilt.
// Breathing: the patient reference translates by breathing_amplitude * sin(2 pi f t) (1.5 mm, 0.25 Hz) along a
// fixed direction, with a 0.2 mrad-scale rotation; with hold_breath_during_pivot (default) the breathing fades
// out over 1 s before the pivot and back in over 1 s after it, so a pivot calibration in the tracker frame
// (the divot is on the patient reference) sees a fixed pivot point.
//
// Occlusions: per body, a number of episodes of fixed length whose start times are drawn (std::mt19937, from
// the seed) uniformly in an allowed window and never overlap each other; the pointer's and the patient
// reference's episodes lie inside the trace phase (never in the pivot or a fiducial rest). Defaults: pointer
// 2 x 0.5 s, patient_ref 1 x 0.3 s, us_probe 1 x 1.0 s (anywhere after the start phase).
//
// Ground-truth registration: T_patient_ref_ct (a fixed, non-trivial rigid transform), fiducials given in
// patient_ref (non-coplanar, ~0.1 m spread) and in CT coordinates, fiducials_ct = T_patient_ref_ct^-1 *
// fiducials_ref. The CT is fixed to the patient: after a bump the true registration is B^-1 * T_patient_ref_ct.
//
// Bump (off by default): at bump_time (s since the start, not looped: a knocked clamp stays knocked when the
// scenario loops) the first reference is displaced relative to the patient by B = (Exp(a * bump_rotation *
// bump_axis), a * bump_translation * bump_direction) (frame: patient_ref before the bump; the rotation is about
// the reference's origin), a rising from 0 to 1 (quintic) over bump_duration, and stays there. The relation
// patient_ref -> patient_ref2 is T_patient_ref2 before and B^-1 * T_patient_ref2 after. The pivot divot is taken
// as fixed to the patient (it is on the reference, but every scripted pivot comes before the bump).
//
// Noise (MarkerPoseSimulator): each marker b_k of a body, mapped to the tracker frame by the true pose, is
// perturbed by a Gaussian with its 3x3 FLE covariance (isotropic fle_rms: sigma = fle_rms / sqrt(3) per axis),
// and the pose is fitted back to the noisy markers by unweighted paired-point least squares (Arun SVD with the
// Umeyama reflection guard). To first order the fitted pose's error is that of markerBodyErrorModel().
#pragma once

#include <array>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "surgnav/core/types.h"

namespace surgnav::sim {

/// Pointer tip in the pointer frame (m): the default scene's nominal pointer -> pointer_tip edge.
inline const Vec3 kPointerTipOffset{0.0, 0.0, -0.16};


/// The bodies the scenario scripts; their frame names are those of the default and consistency scenes.
enum class SimBody { PatientRef = 0, Pointer = 1, UsProbe = 2, PatientRef2 = 3 };
constexpr int kSimBodyCount = 4;
/// "patient_ref", "pointer", "us_probe", "patient_ref2".
const char* frameName(SimBody body);
/// The body of a frame name; false when the scenario does not script that frame.
bool bodyFromFrameName(const std::string& frame, SimBody& body);

enum class SimPhaseKind { Start, Pivot, Transfer, Fiducial, Trace, Landmark };

struct SimPhase {
  SimPhaseKind kind = SimPhaseKind::Start;
  int fiducial = -1;   ///< 0-based fiducial index for Fiducial, the rest's index for Landmark (0 before the
                       ///< trace, 1 after), and for a Transfer the fiducial it goes to (-1 to the trace or a landmark)
  double start = 0.0;  ///< s, scenario time
  double end = 0.0;    ///< s (exclusive)
  std::string name;    ///< "start", "pivot", "transfer", "fiducial <k>", "trace", "landmark <k>" (k 0-based)
  /// Transfer only: the tip's start and end (m, patient frame), and the pointer's wobble angle about the patient
  /// frame's y axis at the start (rad; non-zero when leaving the trace), which decays to the neutral orientation.
  Vec3 from = Vec3::Zero(), to = Vec3::Zero();
  double from_wobble = 0.0;
};

/// Occlusion episode [start, end) of one body (scenario time, s).
struct SimOcclusion {
  SimBody body = SimBody::Pointer;
  double start = 0.0;
  double end = 0.0;
};

/// The scenario's settings. Times in s, lengths in m, angles in rad. Defaults give the 100 s timeline above.
struct SimScenarioConfig {
  double start_duration = 3.0;       ///< "start": pointer still in the divot
  double pivot_duration = 15.0;
  double pivot_cone_half_angle = 25.0 * M_PI / 180.0;
  double pivot_revolutions = 4.0;
  double pivot_ramp = 1.0;           ///< cone opens / closes over this at the ends of the pivot
  double transfer_duration = 1.5;
  double transfer_lift = 0.02;       ///< peak lift of the tip off the straight line, towards the camera
  double rest_duration = 3.0;        ///< per fiducial
  double trace_duration = 53.5;

  double breathing_amplitude = 1.5e-3;  ///< m (peak)
  double breathing_frequency = 0.25;    ///< Hz
  double breathing_rotation = 2e-4;     ///< rad (peak), about a fixed axis
  bool hold_breath_during_pivot = true;
  double breath_hold_ramp = 1.0;        ///< s

  /// Fiducials in patient_ref (m). Default: 6 non-coplanar points on the "patient", ~0.1 m apart.
  std::vector<Vec3> fiducials_ref = defaultFiducialsRef();
  /// Divot on the patient reference (m, patient_ref) in which the pointer pivots.
  Vec3 divot_ref{-0.005, 0.0, -0.03};

  /// The second patient reference in the patient frame: 9 cm from the first along its -y, tilted by ~11 deg in
  /// its marker plane, the marker plane facing the camera like the first's.
  RigidPose T_patient_ref2 = defaultPatientRef2Pose();

  /// Verification rests on the landmark before and after the trace (s each; 0 = none, the default timeline).
  double landmark_rest_duration = 0.0;
  /// The landmark (m, patient frame): inside the fiducial set but not one of them, so a verification on it is
  /// independent of the registration's residuals.
  Vec3 landmark_ref{-0.045, -0.015, -0.115};

  /// Bump of the first reference (header comment). Off while bump_time < 0 or both sizes are 0 (the default).
  double bump_time = -1.0;              ///< s since the start (not looped)
  double bump_duration = 0.05;          ///< s over which the displacement rises (0 = a step)
  double bump_translation = 0.0;        ///< m, >= 0
  Vec3 bump_direction = Vec3::UnitY();  ///< patient_ref frame (normalised here; non-zero when translating)
  double bump_rotation = 0.0;           ///< rad, in [0, pi), about bump_axis through the reference's origin
  Vec3 bump_axis = Vec3::UnitX();       ///< patient_ref frame (normalised here; non-zero when rotating)

  /// Occlusion episodes per body (index = SimBody) and their length (s). patient_ref2's lie in the trace, like
  /// patient_ref's (none by default).
  std::array<int, kSimBodyCount> occlusion_count{{1, 2, 1, 0}};
  std::array<double, kSimBodyCount> occlusion_duration{{0.3, 0.5, 1.0, 0.3}};
  /// Minimum gap between two episodes of one body and from the ends of the allowed window (s).
  double occlusion_margin = 2.0;
  unsigned seed = 1;  ///< drives the occlusion schedule

  static std::vector<Vec3> defaultFiducialsRef();
  static RigidPose defaultPatientRef2Pose();
  /// Whether the scenario bumps the first reference.
  bool bumpEnabled() const { return bump_time >= 0.0 && (bump_translation > 0.0 || bump_rotation > 0.0); }
  /// Throws InvalidInputError naming the field on a negative/non-finite duration, fewer than 3 fiducials ...
  void validate() const;
};

/// Ground truth at one instant.
struct SimTruth {
  double time = 0.0;  ///< scenario time (s), in [0, totalDuration())
  std::array<RigidPose, kSimBodyCount> T_tracker_body;  ///< true T_tracker_<body>, index = SimBody
  std::array<bool, kSimBodyCount> visible{{true, true, true, true}};
  RigidPose T_patient_ref_pointer;  ///< true pointer pose in patient_ref (the reference body, bumped or not)
  RigidPose T_patient_ref_ref2;     ///< true relation T_patient_ref_patient_ref2 (changes only by the bump)
  Vec3 tip_tracker = Vec3::Zero();  ///< true pointer tip (m), tracker frame
  Vec3 tip_ref = Vec3::Zero();      ///< patient_ref frame
  Vec3 tip_ct = Vec3::Zero();       ///< ct frame (fixed to the patient: a bump does not move it)
  int phase = 0;                    ///< index into SimScenario::phases()

  const RigidPose& pose(SimBody b) const { return T_tracker_body[static_cast<int>(b)]; }
  bool isVisible(SimBody b) const { return visible[static_cast<int>(b)]; }
};

class SimScenario {
 public:
  explicit SimScenario(const SimScenarioConfig& config = SimScenarioConfig());

  const SimScenarioConfig& config() const { return config_; }
  /// Length of one run of the scenario (s); 100 s at the defaults.
  double totalDuration() const { return total_; }
  const std::vector<SimPhase>& phases() const { return phases_; }
  /// Index into phases() of the phase at time t (t clamped into [0, totalDuration())).
  int phaseIndexAt(double t) const;
  const SimPhase& phaseAt(double t) const { return phases_[phaseIndexAt(t)]; }
  /// The phase of a kind (and index for Fiducial and Landmark); throws InvalidInputError when there is none.
  const SimPhase& findPhase(SimPhaseKind kind, int fiducial = -1) const;

  /// Ground truth at scenario time t (s); t is clamped into [0, totalDuration()). The bump follows t too.
  SimTruth truth(double t) const;
  /// As truth(), filling `out` (no allocation).
  void truth(double t, SimTruth& out) const { truth(t, t, out); }
  /// As truth() with the script at scenario time t and the bump at `elapsed` s since the start (a looping
  /// simulator passes t modulo totalDuration() and the unlooped time: the reference stays bumped).
  void truth(double t, double elapsed, SimTruth& out) const;

  RigidPose patientPose(double t) const;          ///< T_tracker_patient: the anatomy, breathing
  RigidPose patientRefPose(double t) const;       ///< T_tracker_patient_ref = patientPose(t) * bumpDisplacement(t)
  RigidPose pointerPoseInRef(double t) const;     ///< T_patient_pointer (= T_patient_ref_pointer until a bump)
  RigidPose usProbePoseInRef(double t) const;     ///< T_patient_us_probe
  bool visible(SimBody body, double t) const;

  /// B = T_patient_patient_ref at `elapsed` s since the start: identity before the bump (and without one), the
  /// full displacement from bump_time + bump_duration on.
  RigidPose bumpDisplacement(double elapsed) const;
  /// The change of the relation patient_ref -> patient_ref2 by the whole bump, in the consistency check's
  /// convention (consistency.h): z = [t_after - t_before (m); Log(R_after R_before^T) (rad)], frame patient_ref.
  Vec6 bumpRelationChange() const;
  /// The landmark of the verification rests (m): patient frame and CT.
  const Vec3& landmarkRef() const { return config_.landmark_ref; }
  Vec3 landmarkCt() const;
  const std::vector<SimOcclusion>& occlusions() const { return occlusions_; }

  /// Ground-truth registration: T_patient_ref_ct (the pose of the CT frame in the patient reference) before any
  /// bump, i.e. T_patient_ct; after a bump the true registration is bumpDisplacement(t)^-1 * T_patient_ref_ct().
  const RigidPose& T_patient_ref_ct() const { return T_ref_ct_; }
  const std::vector<Vec3>& fiducialsRef() const { return config_.fiducials_ref; }
  /// fiducials_ct[k] = T_patient_ref_ct^-1 * fiducials_ref[k] (m, ct frame).
  const std::vector<Vec3>& fiducialsCt() const { return fiducials_ct_; }
  const Vec3& divotRef() const { return config_.divot_ref; }
  /// The pointer orientation (in patient_ref) outside the pivot: shaft 30 deg from the reference's z towards
  /// the camera, marker plane facing the camera.
  const Mat3& pointerNeutralRotation() const { return R_pointer_neutral_; }

 private:
  Vec3 tracePoint(double s) const;  ///< trace tip position (patient frame) at s seconds into the trace
  double traceWobble(double s) const;  ///< the pointer's wobble (rad) at s seconds into the trace
  double breathingEnvelope(double t) const;
  void buildTimeline();

  SimScenarioConfig config_;
  double total_ = 0.0;
  std::vector<SimPhase> phases_;
  std::vector<SimOcclusion> occlusions_;
  RigidPose T_tracker_ref0_;
  RigidPose T_ref_ct_;
  std::vector<Vec3> fiducials_ct_;
  Mat3 R_pointer_neutral_ = Mat3::Identity();
  Vec3 breathing_direction_ = Vec3::UnitY();  ///< tracker frame
  Vec3 breathing_axis_ = Vec3::UnitX();       ///< rotation axis, patient_ref frame
  Vec3 trace_center_ = Vec3::Zero();          ///< patient_ref
};

/// Simulated measurement of one marker body: perturbs the body's markers (in the tracker frame) with their FLE
/// and fits the pose back (unweighted SVD). Holds no per-call buffers: measure() does not allocate.
class MarkerPoseSimulator {
 public:
  /// markers_body: marker positions in the body frame (m, >= 3, not collinear). fle_rms: isotropic 3-D RMS FLE
  /// (m, >= 0; 0 = no noise).
  MarkerPoseSimulator(const std::vector<Vec3>& markers_body, double fle_rms);
  /// Per-marker FLE covariances in the TRACKER frame (m^2, as the scene's marker_covariances).
  MarkerPoseSimulator(const std::vector<Vec3>& markers_body, const std::vector<Mat3>& marker_covariances_tracker);

  /// The fitted pose from noisy markers of a body at the true pose T_tracker_body.
  RigidPose measure(const RigidPose& T_tracker_body, std::mt19937& rng) const;
  /// Paired-point least squares fit T with y_k ~ T b_k (Arun SVD, reflection-guarded) of the given points.
  static RigidPose fit(const std::vector<Vec3>& body_points, const std::vector<Vec3>& tracker_points);

  const std::vector<Vec3>& markers() const { return markers_; }

 private:
  std::vector<Vec3> markers_;
  std::vector<Vec3> centred_;  ///< markers minus their centroid
  Vec3 centroid_ = Vec3::Zero();
  std::vector<Mat3> chol_;     ///< lower Cholesky factors of the marker covariances
};

}  // namespace surgnav::sim
