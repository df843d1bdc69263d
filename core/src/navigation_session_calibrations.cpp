// The navigation session's device calibrations (navigation_session.h): the ultrasound probe (~calibrate_us_probe,
// us_calibration.h) and the robot's hand-eye (~calibrate_hand_eye, hand_eye.h). Poses given by stamp are looked up
// in the graph with the time rules; a pose the rules refuse (stale, missing, a gap, leaning on interpolation) is
// left out with its reason, never used. A stored result goes through the write path.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "surgnav/core/errors.h"
#include "surgnav/core/format.h"
#include "surgnav/core/frame_name.h"
#include "surgnav/core/hand_eye.h"
#include "surgnav/core/kinematic_edges.h"
#include "surgnav/core/navigation_session.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/uncertain_transform.h"
#include "session_checks.h"

namespace surgnav {

namespace {

/// The number of poses an offline request gives, by field; the sizes must agree.
void requireSameSize(std::size_t n, std::size_t m, const std::string& a, const std::string& b) {
  if (n != m) {
    throw InvalidInputError("fields '" + a + "' and '" + b + "' differ in size (" + std::to_string(n) + " and " +
                            std::to_string(m) + ")");
  }
}

/// The 6x6 block of a 8x8 (or larger) matrix.
Mat6 rigidBlock(const Eigen::Matrix<double, 8, 8>& C) { return C.topLeftCorner<6, 6>(); }

/// Sum over the inlier poses of e_i^T C_i^-1 e_i: e_i = [log R_Ei; t_Ei] of E_i = (A_i X)^-1 (Y B_i) in the target
/// frame, C_i = Sigma_B + Ad(X^-1) Sigma_A Ad(X^-1)^T (hand_eye.h: a right perturbation of B_i enters e_i as
/// itself, one of A_i through Ad(X^-1)). The stated covariances include the robot's fixed errors (joint origins),
/// which the fit partly absorbs into X and Y: the statistic can only err towards accepting. A floor of 1e-20
/// (0.1 nm, 0.1 nrad) keeps a zero stated error finite: any real residual then contradicts it.
double handEyePlausibility(const HandEyeProblem& p, const HandEyeResult& r, const std::vector<Mat6>& stated_a,
                           const std::vector<Mat6>& stated_b) {
  const RigidPose X = r.hand_to_target.pose(), Y = r.base_to_sensor.pose();
  const RigidPose X_inv = X.inverse();
  const Mat6 Ad = adjoint(X_inv.R, X_inv.t);
  double sum = 0.0;
  for (std::size_t i = 0; i < p.hand_poses.size(); ++i) {
    if (std::binary_search(r.outliers.begin(), r.outliers.end(), i)) continue;
    const RigidPose E = (p.hand_poses[i] * X).inverse() * (Y * p.sensor_poses[i]);
    Vec6 e;
    e << logSO3(E.R), E.t;
    const Mat6 C = stated_b[i] + Ad * stated_a[i] * Ad.transpose() + 1e-20 * Mat6::Identity();
    sum += e.dot(C.ldlt().solve(e));
  }
  return sum;
}

/// The joints between `base` and `hand` on a chain whose links hold both (empty when none does, or the hand is not
/// below the base).
std::vector<const ChainJoint*> jointsBetween(const std::vector<std::shared_ptr<KinematicChainEdges>>& chains,
                                             const std::string& base, const std::string& hand) {
  for (const auto& edges : chains) {
    std::vector<const ChainJoint*> out;
    bool on = edges->chain().rootLink() == base;
    for (const ChainJoint& j : edges->chain().joints()) {
      if (j.parent_link == base) on = true;
      if (on) out.push_back(&j);
      if (on && j.child_link == hand) return out;
    }
  }
  return {};
}

/// The robot model's fixed errors (each joint origin's sigma_origin) are the same at every pose: the fit absorbs
/// them into X and Y instead of averaging them down, and the residuals never show them, so the covariance from the
/// residuals leaves them out. Their effect to first order: per error component (one sigma of it, in its joint's
/// parent link, t* = t + dt, R* = Exp(dtheta) R on the origin) a re-solve with every A_i moved by it, the shifts d_k
/// of [X; Y] (message convention) summed as sum_k d_k d_k^T. T_base_parent[j][i]: joint j's parent link in the base
/// at pose i. Returns that sum (zero without fixed errors).
Mat12 fixedChainErrorCovariance(const HandEyeProblem& problem, const HandEyeResult& r,
                                const std::vector<const ChainJoint*>& joints,
                                const std::vector<std::vector<RigidPose>>& T_base_parent) {
  Mat12 S = Mat12::Zero();
  HandEyeProblem moved = problem;
  moved.reject_outliers = false;  // the solution's own inliers, each moved
  moved.hand_poses.clear();
  moved.sensor_poses.clear();
  const RigidPose X = r.hand_to_target.pose(), Y = r.base_to_sensor.pose();
  for (std::size_t j = 0; j < joints.size(); ++j) {
    for (int c = 0; c < 6; ++c) {
      const double sigma = joints[j]->error.sigma_origin(c);
      if (!(sigma > 0.0)) continue;
      Vec6 delta = Vec6::Zero();
      delta(c) = sigma;
      const Mat3 dR = expSO3(delta.tail<3>());
      const Vec3& t_o = joints[j]->t_parent_joint;
      const RigidPose L{dR, t_o + delta.head<3>() - dR * t_o};
      moved.hand_poses.clear();
      moved.sensor_poses.clear();
      for (std::size_t i = 0; i < problem.hand_poses.size(); ++i) {
        if (std::binary_search(r.outliers.begin(), r.outliers.end(), i)) continue;
        const RigidPose& P = T_base_parent[j][i];
        moved.hand_poses.push_back(P * L * (P.inverse() * problem.hand_poses[i]));
        moved.sensor_poses.push_back(problem.sensor_poses[i]);
      }
      const HandEyeResult m = calibrateHandEye(moved);
      const RigidPose Xm = m.hand_to_target.pose(), Ym = m.base_to_sensor.pose();
      Eigen::Matrix<double, 12, 1> d;
      d << Xm.t - X.t, logSO3(Xm.R * X.R.transpose()), Ym.t - Y.t, logSO3(Ym.R * Y.R.transpose());
      S += d * d.transpose();
    }
  }
  return S;
}

}  // namespace

UsProbeReply NavigationSession::calibrateUsProbe(const UsProbeRequest& req, const std::string& caller) {
  checkFrameName(req.probe_frame, "field 'probe_frame'");
  checkFrameName(req.image_frame, "field 'image_frame'");
  checkFrameName(req.reference_frame, "field 'reference_frame'");
  session_checks::requireSize(req.pixels.size(), "pixels");
  session_checks::requireSize(req.stamps.size(), "stamps");
  session_checks::requireSize(req.probe_poses.size(), "probe_poses");
  session_checks::requireSize(req.targets.size(), "targets");
  if (req.stamps.empty() == req.probe_poses.empty()) {
    throw InvalidInputError("give the probe poses either by 'stamps' (looked up in the graph) or as 'probe_poses', "
                            "one per pixel");
  }
  const bool by_stamp = !req.stamps.empty();
  requireSameSize(req.pixels.size(), by_stamp ? req.stamps.size() : req.probe_poses.size(), "pixels",
                  by_stamp ? "stamps" : "probe_poses");
  if (!req.targets.empty()) requireSameSize(req.pixels.size(), req.targets.size(), "pixels", "targets");
  const std::optional<ImageSpec> image = graph_->imageSpec(req.image_frame);
  UsCalibrationProblem problem;
  problem.pixel_sigma = req.pixel_sigma == 0.0 ? 1.0 : req.pixel_sigma;
  problem.elevation_sigma = req.elevation_sigma != 0.0 ? req.elevation_sigma : image ? image->elevation_sigma : 0.0;
  UsProbeReply reply;
  for (std::size_t i = 0; i < req.pixels.size(); ++i) {
    RigidPose T_ref_probe;
    if (by_stamp) {
      const LookupResult r = graph_->tryLookup(req.reference_frame, req.probe_frame, req.stamps[i]);
      if (!r.ok()) {
        if (r.status == LookupStatus::UnknownFrame || r.status == LookupStatus::NotConnected ||
            r.status == LookupStatus::Uncalibrated) {
          throw InvalidInputError("calibrate_us_probe: " + r.message);
        }
        reply.refused.push_back("image " + std::to_string(i) + " at " + toString(req.stamps[i]) + ": " +
                                toString(r.status) + ": " + r.message);
        continue;
      }
      T_ref_probe = r.T_target_source.pose();
    } else {
      T_ref_probe = req.probe_poses[i];
    }
    problem.pixels.push_back(req.pixels[i]);
    problem.probe_poses.push_back(T_ref_probe);
    if (!req.targets.empty()) problem.targets.push_back(req.targets[i]);
  }
  const std::string what = "calibrate_us_probe '" + req.probe_frame + "' -> '" + req.image_frame + "'";
  try {
    reply.result = surgnav::calibrateUsProbe(problem);
  } catch (const Error& e) {
    throw DegenerateInputError(what + ": " + e.what() +
                               (reply.refused.empty() ? "" : " (" + std::to_string(reply.refused.size()) +
                                                                 " image(s) refused by their stamps)"));
  }
  const UsCalibrationResult& r = reply.result;
  // Plausibility (CONVENTIONS.md section 9): the whitened residuals against the stated noise.
  const std::size_t n = problem.pixels.size() - r.outliers.size();
  const int dof = static_cast<int>(3 * n) - (problem.targets.empty() ? 11 : 8);
  reply.plausibility = r.sigma_hat * r.sigma_hat * std::max(dof, 1);
  reply.plausibility_limit = chi2invAnyDof(0.999, std::max(dof, 1));
  std::ostringstream msg;
  msg.precision(4);
  msg << what << ": pixel spacing " << r.pixel_spacing.x() * 1e3 << " x " << r.pixel_spacing.y() * 1e3
      << " mm/pixel, translation " << r.T_probe_image.t.norm() * 1e3 << " mm from the probe origin, residual "
      << r.residual_rms * 1e3 << " mm RMS over " << n << " images (" << r.outliers.size() << " outliers";
  if (!reply.refused.empty()) msg << ", " << reply.refused.size() << " refused by their stamps";
  msg << "), residuals / stated noise " << r.sigma_hat;
  for (const std::string& w : r.warnings) msg << "; warning: " << w;
  if (req.store) {
    if (reply.plausibility > reply.plausibility_limit && !req.force) {
      std::ostringstream e;
      e << what << ": not stored: the residuals contradict pixel_sigma " << problem.pixel_sigma
        << " px (sum of whitened squared residuals " << reply.plausibility << " > chi2inv(0.999, " << dof
        << ") = " << reply.plausibility_limit << ", residual " << r.residual_rms * 1e3
        << " mm RMS); check the segmentation and pixel_sigma, or store with force";
      throw InvalidInputError(e.str());
    }
    ImageSpec spec;
    spec.pixel_spacing = r.pixel_spacing;
    spec.pixel_spacing_sigma = Eigen::Vector2d(std::sqrt(std::max(r.covariance(6, 6), 0.0)),
                                               std::sqrt(std::max(r.covariance(7, 7), 0.0)));
    spec.elevation_sigma = problem.elevation_sigma;
    Provenance provenance = session_checks::provenanceNow("us_probe_calibration", static_cast<int64_t>(n), r.residual_rms);
    if (reply.plausibility > reply.plausibility_limit) provenance.note = "stored with force (implausible residuals)";
    StaticEdge edge = StaticEdge::measured(req.probe_frame, req.image_frame, r.T_probe_image.R, r.T_probe_image.t,
                                           rigidBlock(r.covariance), std::nullopt, scene_.bound_sigmas, provenance);
    edge.image = spec;
    msg << "; " << write("calibrate_us_probe", caller, edge, true);
    reply.stored = true;
  }
  reply.message = msg.str();
  return reply;
}

HandEyeReply NavigationSession::calibrateHandEye(const HandEyeRequest& req, const std::string& caller) {
  for (const auto& [name, field] : {std::make_pair(&req.base_frame, "base_frame"), std::make_pair(&req.hand_frame, "hand_frame"),
                                    std::make_pair(&req.sensor_frame, "sensor_frame"),
                                    std::make_pair(&req.target_frame, "target_frame")}) {
    checkFrameName(*name, std::string("field '") + field + "'");
  }
  session_checks::requireSize(req.stamps.size(), "stamps");
  session_checks::requireSize(req.hand_poses.size(), "hand_poses");
  session_checks::requireSize(req.sensor_poses.size(), "sensor_poses");
  const bool by_stamp = !req.stamps.empty();
  if (by_stamp == !(req.hand_poses.empty() && req.sensor_poses.empty())) {
    throw InvalidInputError("give the poses either by 'stamps' (both looked up in the graph) or as 'hand_poses' and "
                            "'sensor_poses'");
  }
  if (!by_stamp) requireSameSize(req.hand_poses.size(), req.sensor_poses.size(), "hand_poses", "sensor_poses");
  const double max_distance = req.max_sample_distance == 0.0 ? kHandEyeMaxSampleDistance : req.max_sample_distance;
  if (!(std::isfinite(max_distance) && max_distance > 0.0)) {
    throw InvalidInputError("field 'max_sample_distance' must be > 0 s, got " + fmt(req.max_sample_distance));
  }
  HandEyeProblem problem;
  problem.rotation_weight = req.rotation_weight == 0.0 ? 0.1 : req.rotation_weight;
  HandEyeReply reply;
  std::vector<Mat6> stated_a, stated_b;  // by stamp: each pose's covariances (internal convention, child frame)
  // By stamp on a kinematic chain: the joints from the base to the hand, and per joint its parent link in the base at
  // each pose (for the robot model's fixed errors, fixedChainErrorCovariance).
  const std::vector<const ChainJoint*> joints =
      by_stamp ? jointsBetween(chains_, req.base_frame, req.hand_frame) : std::vector<const ChainJoint*>{};
  std::vector<std::vector<RigidPose>> T_base_parent(joints.size());
  const std::size_t n = by_stamp ? req.stamps.size() : req.hand_poses.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (!by_stamp) {
      problem.hand_poses.push_back(req.hand_poses[i]);
      problem.sensor_poses.push_back(req.sensor_poses[i]);
      continue;
    }
    // Both at one time, with the time rules: a marker or joint state that is not fresh there refuses the pose.
    const LookupResult a = graph_->tryLookup(req.base_frame, req.hand_frame, req.stamps[i]);
    const LookupResult b = graph_->tryLookup(req.sensor_frame, req.target_frame, req.stamps[i]);
    std::string why;
    for (const LookupResult* r : {&a, &b}) {
      if (!r->ok()) {
        if (r->status == LookupStatus::UnknownFrame || r->status == LookupStatus::NotConnected ||
            r->status == LookupStatus::Uncalibrated) {
          throw InvalidInputError("calibrate_hand_eye: " + r->message);
        }
        why = std::string(toString(r->status)) + ": " + r->message;
      } else if (r->sample_distance > max_distance) {
        why = "'" + r->path_names.front() + "' in '" + r->path_names.back() + "': the nearest sample is " +
              fmt(r->sample_distance * 1e3) + " ms from the stamp (max_sample_distance " + fmt(max_distance * 1e3) +
              " ms): the pose would be interpolated across the motion";
      }
      if (!why.empty()) break;
    }
    if (!why.empty()) {
      reply.refused.push_back("pose " + std::to_string(i) + " at " + toString(req.stamps[i]) + ": " + why);
      continue;
    }
    for (std::size_t j = 0; j < joints.size(); ++j) {
      T_base_parent[j].push_back(joints[j]->parent_link == req.base_frame
                                     ? RigidPose{}
                                     : graph_->lookup(req.base_frame, joints[j]->parent_link, req.stamps[i])
                                           .T_target_source.pose());
    }
    problem.hand_poses.push_back(a.T_target_source.pose());
    problem.sensor_poses.push_back(b.T_target_source.pose());
    stated_a.push_back(a.T_target_source.covariance());
    stated_b.push_back(b.T_target_source.covariance());
  }
  const std::string what = "calibrate_hand_eye '" + req.hand_frame + "' -> '" + req.target_frame + "', '" +
                           req.base_frame + "' in '" + req.sensor_frame + "'";
  try {
    reply.result = surgnav::calibrateHandEye(problem);
  } catch (const Error& e) {
    throw DegenerateInputError(what + ": " + e.what() +
                               (reply.refused.empty() ? "" : " (" + std::to_string(reply.refused.size()) +
                                                                 " pose(s) refused by their stamps: " + reply.refused.front() +
                                                                 (reply.refused.size() > 1 ? ", ..." : "") + ")"));
  }
  Mat12 fixed = Mat12::Zero();
  if (!joints.empty()) {
    fixed = fixedChainErrorCovariance(problem, reply.result, joints, T_base_parent);
    HandEyeResult& w = reply.result;
    w.joint_covariance += fixed;
    w.hand_to_target = UncertainTransform::fromMessage(w.hand_to_target.rotation(), w.hand_to_target.translation(),
                                                       w.joint_covariance.topLeftCorner<6, 6>());
    w.base_to_sensor = UncertainTransform::fromMessage(w.base_to_sensor.rotation(), w.base_to_sensor.translation(),
                                                       w.joint_covariance.bottomRightCorner<6, 6>());
  }
  const HandEyeResult& r = reply.result;
  if (by_stamp) {
    const std::size_t used = problem.hand_poses.size() - r.outliers.size();
    reply.plausibility = handEyePlausibility(problem, r, stated_a, stated_b);
    reply.plausibility_limit = chi2invAnyDof(0.999, std::max(1, 6 * static_cast<int>(used) - 12));
  }
  // The X edge's child: a tracked target already has its tracker as parent (CalibrateHandEye.srv).
  reply.x_child_frame = !req.x_child_frame.empty() ? req.x_child_frame
                        : graph_->hasFrame(req.target_frame) && graph_->edgeKind(req.target_frame) == EdgeKind::Tracked
                            ? req.target_frame + "_kinematic"
                            : req.target_frame;
  std::ostringstream msg;
  msg.precision(4);
  msg << what << ": residuals " << r.rotation_residual_rms * 180.0 / M_PI << " deg / "
      << r.translation_residual_rms * 1e3 << " mm RMS over " << problem.hand_poses.size() - r.outliers.size()
      << " poses (" << r.outliers.size() << " outliers";
  if (!reply.refused.empty()) msg << ", " << reply.refused.size() << " refused by their stamps";
  msg << "), rotation spread " << r.rotation_spread * 180.0 / M_PI << " deg";
  if (!fixed.isZero()) {
    msg << ", the robot model's fixed errors add " << std::sqrt(fixed.block<3, 3>(0, 0).trace()) * 1e3 << " mm to X and "
        << std::sqrt(fixed.block<3, 3>(6, 6).trace()) * 1e3 << " mm to Y (RMS)";
  }
  if (reply.plausibility >= 0.0) {
    msg << ", residuals against the stated errors " << reply.plausibility << " (limit " << reply.plausibility_limit << ")";
  }
  for (const std::string& w : r.warnings) msg << "; warning: " << w;
  if (req.store) {
    if (reply.plausibility > reply.plausibility_limit && !req.force) {
      std::ostringstream e;
      e.precision(4);
      e << what << ": not stored: the residuals contradict the marker's and the robot's stated errors (sum of "
        << "whitened squared residuals " << reply.plausibility << " > chi2inv(0.999, "
        << 6 * static_cast<int>(problem.hand_poses.size() - r.outliers.size()) - 12 << ") = " << reply.plausibility_limit
        << ", residuals " << r.rotation_residual_rms * 180.0 / M_PI << " deg / " << r.translation_residual_rms * 1e3
        << " mm RMS); check the marker's error model, the joint errors and the device clocks, or store with force";
      throw InvalidInputError(e.str());
    }
    // Y is stored as the parent edge of the base: sensor -> base, T_sensor_base = Y^-1.
    const std::string base_parent = graph_->hasFrame(req.base_frame) ? graph_->parentOf(req.base_frame) : "";
    if (base_parent != req.sensor_frame) {
      throw InvalidInputError(what + ": not stored: Y is stored as the edge '" + req.sensor_frame + "' -> '" +
                              req.base_frame + "', but '" + req.base_frame + "' hangs off '" + base_parent +
                              "' (declare the robot's attachment under the tracker, a placeholder until calibrated)");
    }
    Provenance provenance = session_checks::provenanceNow(
        "hand_eye", static_cast<int64_t>(problem.hand_poses.size() - r.outliers.size()), r.translation_residual_rms);
    if (reply.plausibility > reply.plausibility_limit) provenance.note = "stored with force (implausible residuals)";
    const UncertainTransform Y_inv = r.base_to_sensor.inverse();
    const std::vector<WriteRequest> writes = {
        WriteRequest{"calibrate_hand_eye", caller, StaticEdge(req.hand_frame, reply.x_child_frame, r.hand_to_target, provenance), true},
        WriteRequest{"calibrate_hand_eye", caller, StaticEdge(req.sensor_frame, req.base_frame, Y_inv, provenance), true}};
    const WriteResult w = store_->writeAll(writes);
    if (!w.accepted) throw Error(w.message);
    listener_.log(LogLevel::Info, "calibrate_hand_eye by " + (caller.empty() ? std::string("?") : caller) + ": " + w.message);
    msg << "; " << w.message;
    reply.stored = true;
  }
  reply.message = msg.str();
  return reply;
}

}  // namespace surgnav
