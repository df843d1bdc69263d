// libFuzzer target: the message conversions that take outside data (include/surgnav/ros/conversions.h) and the
// tracker-input rules behind them (surgnav::TrackedBody::ingest into a FrameGraph built from a small scene).
//
// The input is a program: each step reads an opcode byte, then the doubles it needs. A double is decoded from a
// tag byte: raw 8 bytes (any bit pattern: NaN payloads, Inf, subnormals, huge), a small multiple of 1/16, an entry
// of a table of edge values (NaN, +-Inf, DBL_MAX, DBL_MIN, subnormals, 1 +- 1e-2, 2^32, ...), or raw 4-byte float.
// Quaternions, poses and covariances are either raw values or shaped (normalised times 1 + delta, A A^T, a
// diagonal) so that acceptance paths are reached as well as refusals.
//
// Invariants (a violation aborts: a finding):
// - no crash, no undefined behaviour, no leak; a refusal is surgnav::InvalidInputError, nothing else escapes;
// - accepted: toRigid -> finite R (orthonormal, det +1) and t; toUnitQuaternion -> finite unit quaternion;
//   scaledCovariance -> finite; toUncertainTransform -> finite R, t, covariance, error-source bounds;
//   toStaticEdge -> finite orthonormal R, finite t, covariance and bounds copied as given, and an edge the frame
//   graph accepts is finite; toRosTime -> nsec < 1e9 and the time within 1 ns (+ rounding) of the input;
// - TrackedBody::ingest: never throws; Accepted gives a finite T_tracker_body inside max_distance, a refusal is
//   counted (received = accepted + lost + rejected, per body) and never "unexpected"; a valid lookup through the
//   graph afterwards (the body in the tracker, the pointer tip in CT across two tracked bodies) is finite.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "fuzz_common.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/scene_graph.h"
#include "surgnav/core/tracked_body.h"
#include "surgnav/ros/conversions.h"

using namespace surgnav;
using namespace surgnav::ros_conv;
using surgnav::fuzz::finding;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

const double kEdgeValues[32] = {
    0.0, -0.0, 1.0, -1.0, kNaN, -kNaN, kInf, -kInf,
    std::numeric_limits<double>::max(), -std::numeric_limits<double>::max(), std::numeric_limits<double>::min(),
    std::numeric_limits<double>::denorm_min(), -std::numeric_limits<double>::denorm_min(), 1e308, 1e-308, 1e154,
    1e-154, 1.0 + 1e-2, 1.0 - 1e-2, 1.0 + 1.0000001e-2, 0.5, 2.0, 1e-3, 1e3,
    1e6, 1e-6, 4294967295.0, 4294967296.0, 4294967295.9999995, 0.70710678118654752, 1e-320, 1e-2};

/// The fuzzer's bytes as a stream of bytes and doubles (zeros once exhausted).
class Input {
 public:
  Input(const uint8_t* data, std::size_t size) : p_(data), n_(size) {}
  bool empty() const { return n_ == 0; }
  uint8_t byte() {
    if (n_ == 0) return 0;
    --n_;
    return *p_++;
  }
  uint32_t u32() {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(byte()) << (8 * i);
    return v;
  }
  double value() {
    const uint8_t tag = byte();
    switch (tag >> 6) {
      case 0: {  // raw double
        uint64_t bits = 0;
        for (int i = 0; i < 8; ++i) bits |= static_cast<uint64_t>(byte()) << (8 * i);
        double d;
        std::memcpy(&d, &bits, sizeof d);
        return d;
      }
      case 1: return static_cast<int8_t>(byte()) / 16.0;
      case 2: return kEdgeValues[tag & 31u] * ((tag & 32u) ? -1.0 : 1.0);
      default: {  // raw float
        const uint32_t bits = u32();
        float f;
        std::memcpy(&f, &bits, sizeof f);
        return f;
      }
    }
  }

 private:
  const uint8_t* p_;
  std::size_t n_;
};

// ----- shaped inputs -----

geometry_msgs::Quaternion quaternion(Input& in) {
  geometry_msgs::Quaternion q;
  const uint8_t mode = in.byte();
  q.x = in.value();
  q.y = in.value();
  q.z = in.value();
  q.w = in.value();
  if (mode & 1u) {  // near-unit: normalised, times 1 + delta
    const double n = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
    const double f = (1.0 + (mode & 2u ? in.value() : static_cast<int8_t>(in.byte()) * 1e-4)) / n;
    q.x *= f;
    q.y *= f;
    q.z *= f;
    q.w *= f;
  }
  return q;
}

geometry_msgs::Pose pose(Input& in) {
  geometry_msgs::Pose p;
  p.position.x = in.value();
  p.position.y = in.value();
  p.position.z = in.value();
  p.orientation = quaternion(in);
  return p;
}

geometry_msgs::Transform transform(Input& in) {
  geometry_msgs::Transform tf;
  tf.translation.x = in.value();
  tf.translation.y = in.value();
  tf.translation.z = in.value();
  tf.rotation = quaternion(in);
  return tf;
}

boost::array<double, 36> covariance(Input& in) {
  boost::array<double, 36> a{};
  const uint8_t mode = in.byte() % 4;
  if (mode == 0) {  // raw
    for (double& v : a) v = in.value();
  } else if (mode == 1) {  // A A^T (symmetric PSD unless it overflows)
    Eigen::Matrix<double, 6, 6> A;
    for (int i = 0; i < 36; ++i) A.data()[i] = in.value();
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(a.data()) = A * A.transpose();
  } else if (mode == 2) {  // diagonal of squares
    for (int i = 0; i < 6; ++i) {
      const double s = in.value();
      a[7 * i] = s * s;
    }
  } else {  // a realistic tracker covariance, diagonal scaled by a fuzzed factor
    const double f = in.value();
    for (int i = 0; i < 6; ++i) a[7 * i] = (i < 3 ? 1e-7 : 1e-5) * f;
  }
  return a;
}

boost::array<double, 6> bounds(Input& in) {
  boost::array<double, 6> b{};
  if (in.byte() & 1u)
    for (double& v : b) v = in.value();
  return b;
}

double scale(Input& in) {
  switch (in.byte() % 3) {
    case 0: return 1.0;
    case 1: return 1e-3;
    default: return in.value();
  }
}

double tolerance(Input& in) { return (in.byte() & 1u) ? in.value() : 1e-2; }

// ----- checks -----

bool isRotation(const Mat3& R) {
  return R.allFinite() && (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff() <= 1e-9 &&
         std::abs(R.determinant() - 1.0) <= 1e-9;
}

void checkRigid(const RigidPose& T, const char* what) {
  if (!T.t.allFinite()) finding("%s accepted a non-finite translation (%g, %g, %g)", what, T.t.x(), T.t.y(), T.t.z());
  if (!isRotation(T.R)) finding("%s accepted a rotation that is not finite and orthonormal", what);
}

bool finiteResult(const LookupResult& r) {
  const UncertainTransform& T = r.T_target_source;
  return T.rotation().allFinite() && T.translation().allFinite() && T.covariance().allFinite() &&
         r.point.point.position.allFinite() && r.point.point.covariance.allFinite() &&
         r.point.point.worst_case_axes.allFinite() && std::isfinite(r.point.position.rms) &&
         std::isfinite(r.point.position.bound) && std::isfinite(r.point.position.worst_case) &&
         std::isfinite(r.point.orientation.rms) && std::isfinite(r.point.orientation.bound) &&
         std::isfinite(r.point.orientation.worst_case);
}

void checkLookup(const FrameGraph& g, const std::string& target, const std::string& source, Stamp time) {
  const LookupResult r = g.tryLookup(target, source, time);
  if (r.ok() && !finiteResult(r))
    finding("lookup %s <- %s at %.17g is valid with non-finite numbers", target.c_str(), source.c_str(), time);
}

// ----- the conversions -----

void fuzzToRigidPose(Input& in) {
  const geometry_msgs::Pose p = pose(in);
  const double s = scale(in), tol = tolerance(in);
  RigidPose T;
  if (fuzz::acceptedOrRefused<InvalidInputError>("toRigid(Pose)", [&] { T = toRigid(p, "fuzz pose", s, tol); }))
    checkRigid(T, "toRigid(Pose)");
}

void fuzzToRigidTransform(Input& in) {
  const geometry_msgs::Transform tf = transform(in);
  const double s = scale(in), tol = tolerance(in);
  RigidPose T;
  if (fuzz::acceptedOrRefused<InvalidInputError>("toRigid(Transform)",
                                                 [&] { T = toRigid(tf, "fuzz transform", s, tol); }))
    checkRigid(T, "toRigid(Transform)");
}

void fuzzToUnitQuaternion(Input& in) {
  const geometry_msgs::Quaternion q = quaternion(in);
  const double tol = tolerance(in);
  Quat e;
  if (fuzz::acceptedOrRefused<InvalidInputError>("toUnitQuaternion",
                                                 [&] { e = toUnitQuaternion(q, "fuzz", "orientation", tol); })) {
    if (!e.coeffs().allFinite() || !(std::abs(e.norm() - 1.0) <= 1e-12))
      finding("toUnitQuaternion accepted (%g, %g, %g, %g) with tolerance %g and gave norm %g", q.x, q.y, q.z, q.w, tol,
              e.norm());
  }
}

void fuzzScaledCovariance(Input& in) {
  const boost::array<double, 36> a = covariance(in);
  const double s = scale(in);
  Mat6 C;
  if (fuzz::acceptedOrRefused<InvalidInputError>("scaledCovariance", [&] { C = scaledCovariance(a, s); })) {
    if (!C.allFinite()) finding("scaledCovariance(scale %g) accepted a covariance and returned a non-finite one", s);
  }
}

void fuzzToUncertainTransform(Input& in) {
  const geometry_msgs::Transform tf = transform(in);
  const boost::array<double, 36> cov = covariance(in);
  std::optional<Vec6> b;
  if (in.byte() & 1u) b = toVec6(bounds(in));
  const double sigmas = (in.byte() & 1u) ? in.value() : kDefaultBoundSigmas;
  const double tol = tolerance(in);
  UncertainTransform T;
  if (!fuzz::acceptedOrRefused<InvalidInputError>(
          "toUncertainTransform", [&] { T = toUncertainTransform(tf, cov, "fuzz edge", b, sigmas, tol); }))
    return;
  if (!isRotation(T.rotation()) || !T.translation().allFinite())
    finding("toUncertainTransform accepted a non-finite or non-orthonormal transform");
  if (!T.covariance().allFinite() || !T.messageCovariance().allFinite())
    finding("toUncertainTransform accepted a covariance (largest |entry| %g) and holds a non-finite one (internal "
            "finite %d, message finite %d)",
            toMat6(cov).cwiseAbs().maxCoeff(), T.covariance().allFinite(), T.messageCovariance().allFinite());
  for (const ErrorSource& s : T.errorSources())
    if (!s.bound.allFinite() || (s.bound.array() < 0.0).any() || !s.u.allFinite())
      finding("toUncertainTransform accepted an error source with non-finite or negative bounds");
}

const char* const kFrameNames[8] = {"a", "b", "tracker", "", "a b", "/a", "pointer_tip", "a"};

void fuzzToStaticEdge(Input& in) {
  const std::string parent = kFrameNames[in.byte() % 8], child = kFrameNames[in.byte() % 8];
  const geometry_msgs::Transform tf = transform(in);
  const boost::array<double, 36> cov = covariance(in);
  const boost::array<double, 6> b = bounds(in);
  const double tol = tolerance(in);
  StaticEdge e;
  if (!fuzz::acceptedOrRefused<InvalidInputError>(
          "toStaticEdge", [&] { e = toStaticEdge(parent, child, tf, cov, b, "fuzz set_transform", tol); }))
    return;
  checkRigid(RigidPose{e.rotation, e.translation}, "toStaticEdge");
  // The covariance and bounds are copied as given (the write path validates them).
  if (std::memcmp(toArray36(e.covariance).data(), cov.data(), sizeof(double) * 36) != 0)
    finding("toStaticEdge did not copy the covariance");
  const bool all_zero = std::all_of(b.begin(), b.end(), [](double v) { return v == 0.0; });
  if (all_zero != !e.bounds.has_value()) finding("toStaticEdge: bounds given %d, kept %d", !all_zero, e.bounds.has_value());
  if (e.bounds && std::memcmp(e.bounds->data(), b.data(), sizeof(double) * 6) != 0)
    finding("toStaticEdge did not copy the bounds");
  // What the graph accepts of it is finite.
  FrameGraph g;
  if (!fuzz::acceptedOrRefused("FrameGraph::addStatic", [&] { g.addStatic(e); })) return;
  for (const StaticEdge& s : g.staticEdges()) {
    if (!isRotation(s.rotation) || !s.translation.allFinite() || !s.covariance.allFinite() ||
        (s.bounds && !s.bounds->allFinite()))
      finding("FrameGraph::addStatic accepted a non-finite edge %s", s.name().c_str());
  }
  checkLookup(g, parent, child, 0.0);
  checkLookup(g, child, parent, 0.0);
}

void fuzzToRosTime(Input& in) {
  const double s = in.value();
  ros::Time t;
  if (!fuzz::acceptedOrRefused<InvalidInputError>("toRosTime", [&] { t = toRosTime(s); })) return;
  if (!std::isfinite(s) || s < 0.0) finding("toRosTime accepted %.17g", s);
  if (t.nsec >= 1000000000u) finding("toRosTime(%.17g) gave nsec %u", s, t.nsec);
  const double back = static_cast<double>(t.sec) + 1e-9 * static_cast<double>(t.nsec);
  if (!(std::abs(back - s) <= 1e-9 + 4.0 * std::numeric_limits<double>::epsilon() * s))
    finding("toRosTime(%.17g) gave %u.%09u (off by %g s)", s, t.sec, t.nsec, back - s);
}

// ----- tracker input -----

const char* const kScene = R"(
frames: [tracker]
tracked_bodies:
  - frame: pointer
    parent: tracker
    topic: /fuzz/pointer
    message_type: PoseStamped
    max_age: 0.5
    error_model: {type: fixed, sigmas: [0.0003, 0.0003, 0.0003, 0.002, 0.002, 0.002]}
  - frame: patient_ref
    parent: tracker
    topic: /fuzz/patient_ref
    message_type: PoseWithCovarianceStamped
    unit_scale: 0.001
    max_distance: 5.0
    error_model: {type: message}
  - frame: us_probe
    parent: tracker
    topic: /fuzz/us_probe
    message_type: PoseStamped
    fit_error_topic: /fuzz/us_probe/fit_error
    error_model:
      type: markers
      markers: [[0, 0, 0], [0.05, 0, 0], [0, 0.08, 0], [0.03, 0.03, 0.02]]
      fle_rms: 0.00025
  - frame: needle
    parent: tracker
    topic: /fuzz/needle
    message_type: PoseWithCovarianceStamped
    error_model:
      type: markers
      markers: [[0, 0, 0], [0.04, 0, 0], [0, 0.06, 0.01]]
      marker_covariances: [[1e-8, 0, 0, 0, 2e-8, 0, 0, 0, 4e-8], [1e-8, 0, 0, 0, 1e-8, 0, 0, 0, 1e-8],
                           [3e-8, 1e-9, 0, 1e-9, 1e-8, 0, 0, 0, 1e-8]]
      fit: ml
static_edges:
  - {parent: pointer, child: pointer_tip, translation: [0, 0, -0.15], sigmas: [0.0003, 0.0003, 0.0003, 0, 0, 0]}
  - {parent: patient_ref, child: ct, translation: [0.05, 0.1, -0.02], quaternion: [0.5, 0.5, 0.5, 0.5],
     sigmas: [0.001, 0.001, 0.001, 0.002, 0.002, 0.002]}
)";

const SceneConfig& scene() {
  static const SceneConfig s = parseSceneConfig(std::string(kScene), "fuzz scene");
  return s;
}

constexpr double kBaseTime = 1000.0;
const char* const kFrameIds[4] = {"tracker", "", "/tracker", "camera"};

ros::Time rosTimeOf(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0.0 || seconds >= 4294967295.0) return ros::Time(0, 0);
  const double sec = std::floor(seconds);
  const uint32_t nsec = std::min<uint32_t>(999999999u, static_cast<uint32_t>((seconds - sec) * 1e9));
  return ros::Time(static_cast<uint32_t>(sec), nsec);
}

struct Tracker {
  std::unique_ptr<FrameGraph> graph = buildFrameGraph(scene(), true);
  std::vector<std::unique_ptr<TrackedBody>> bodies;
  std::vector<std::uint64_t> sent;
  double last_stamp = kBaseTime;

  Tracker() {
    for (const TrackedBodyConfig& b : scene().tracked_bodies) bodies.push_back(std::make_unique<TrackedBody>(b));
    sent.assign(bodies.size(), 0);
    graph->setCurrentTime(kBaseTime);
  }

  void clock(Input& in) {
    // The ROS clock: finite, >= 0 (playback may jump back).
    const double now = std::max(0.0, kBaseTime + in.value());
    if (std::isfinite(now)) graph->setCurrentTime(now);
  }

  void fitError(Input& in) { bodies[2]->setFitError(in.value()); }

  void message(Input& in) {
    const std::size_t k = in.byte() % bodies.size();
    TrackedBody& body = *bodies[k];
    std_msgs::Header header;
    header.frame_id = kFrameIds[in.byte() % 4];
    const uint8_t stamp_mode = in.byte();
    switch (stamp_mode % 4) {
      case 0: header.stamp = ros::Time(0, 0); break;
      case 1: header.stamp = rosTimeOf(graph->now() + static_cast<int8_t>(in.byte()) * 0.01); break;
      case 2: {
        const uint32_t sec = in.u32();
        header.stamp = ros::Time(sec, in.u32() % 1000000000u);
        break;
      }
      default:
        last_stamp += 0.001 * (stamp_mode >> 2);
        header.stamp = rosTimeOf(last_stamp);
        break;
    }
    geometry_msgs::Pose p = pose(in);
    if (in.byte() & 1u) {  // millimetres for the mm body, metres otherwise: small realistic positions
      p.position.x = in.value() * 0.01;
      p.position.y = in.value() * 0.01;
      p.position.z = in.value() * 0.01;
    }
    const boost::array<double, 36> cov = covariance(in);
    const bool with_cov = body.config().message_type == TrackerMessageType::PoseWithCovarianceStamped;
    const double receive = std::max(0.0, graph->now() + (in.byte() & 1u ? 0.0 : 0.002));
    const TrackerMessage msg = toTrackerMessage(header, p, with_cov ? &cov : nullptr, receive);
    RigidPose T{Mat3::Zero(), Vec3::Constant(kNaN)};
    SampleOutcome outcome = SampleOutcome::RejectedOther;
    ++sent[k];
    fuzz::acceptedOrRefused<fuzz::Never>("TrackedBody::ingest", [&] { outcome = body.ingest(*graph, msg, &T); });
    if (outcome == SampleOutcome::Accepted) {
      checkRigid(T, "TrackedBody::ingest");
      if (!(T.t.norm() <= body.config().max_distance))
        finding("ingest accepted a body %g m from the tracker (max_distance %g)", T.t.norm(),
                body.config().max_distance);
      checkLookup(*graph, "tracker", body.config().frame, msg.stamp);
    }
    const BodyHealth h = body.health();
    if (h.last_rejection.rfind("unexpected", 0) == 0)
      finding("ingest of body '%s' hit an unexpected exception: %s", h.frame.c_str(), h.last_rejection.c_str());
    checkLookup(*graph, "tracker", body.config().frame, 0.0);
    checkLookup(*graph, "ct", "pointer_tip", 0.0);
  }

  void checkCounters() const {
    for (std::size_t k = 0; k < bodies.size(); ++k) {
      const BodyHealth h = bodies[k]->health();
      const std::uint64_t rejected = h.rejected_frame_id + h.rejected_quaternion + h.rejected_distance +
                                     h.rejected_covariance + h.rejected_out_of_order + h.rejected_future +
                                     h.rejected_other;
      if (h.received != sent[k] || h.accepted + h.lost + rejected != h.received)
        finding("body '%s': %llu sent, %llu received = %llu accepted + %llu lost + %llu rejected", h.frame.c_str(),
                static_cast<unsigned long long>(sent[k]), static_cast<unsigned long long>(h.received),
                static_cast<unsigned long long>(h.accepted), static_cast<unsigned long long>(h.lost),
                static_cast<unsigned long long>(rejected));
    }
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  Input in(data, size);
  std::unique_ptr<Tracker> tracker;  // built on the first tracker step
  for (int step = 0; step < 64 && !in.empty(); ++step) {
    switch (in.byte() % 10) {
      case 0: fuzzToRigidPose(in); break;
      case 1: fuzzToRigidTransform(in); break;
      case 2: fuzzToUnitQuaternion(in); break;
      case 3: fuzzScaledCovariance(in); break;
      case 4: fuzzToUncertainTransform(in); break;
      case 5: fuzzToStaticEdge(in); break;
      case 6: fuzzToRosTime(in); break;
      default: {
        if (!tracker) tracker = std::make_unique<Tracker>();
        const uint8_t op = in.byte() % 8;
        if (op == 0) tracker->clock(in);
        else if (op == 1) tracker->fitError(in);
        else tracker->message(in);
      }
    }
  }
  if (tracker) tracker->checkCounters();
  return 0;
}
