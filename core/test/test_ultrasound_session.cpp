// Ultrasound through the session (CONVENTIONS.md section 9; doc/ultrasound.md): pixels as a query unit (the spacing
// and beam-thickness errors at (u, v), analytic and Monte Carlo), pixel watches, ~calibrate_us_probe by stamps (a
// stamp the time rules refuse leaves its image out by name), the plausibility rule, and a stored calibration (edge and
// spacing) that survives a restart.
#include <gtest/gtest.h>

#include <random>

#include "session_test_helpers.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/calibration_file.h"
#include "surgnav/core/format.h"

using namespace surgnav;
using namespace surgnav::session_test;

namespace {

// The probe and the patient reference tracked (fixed sigmas, or exact), the image under the probe with a nominal
// guess and its pixel geometry, a CT registration.
std::string usScene(double probe_sigma) {
  const std::string s = fmt(probe_sigma, 17);
  return R"(
frames: [tracker]
tracked_bodies:
  - {frame: patient_ref, parent: tracker, topic: /ref, max_age: 0.2,
     error_model: {type: fixed, sigmas: [)" + s + ", " + s + ", " + s + ", " + s + ", " + s + ", " + s + R"(]}}
  - {frame: us_probe, parent: tracker, topic: /probe, max_age: 0.2,
     error_model: {type: fixed, sigmas: [)" + s + ", " + s + ", " + s + ", " + s + ", " + s + ", " + s + R"(]}}
static_edges:
  - parent: us_probe
    child: us_image
    translation: [0.03, 0.02, -0.09]
    rpy: [1.5707963267948966, 0, 0]
    sigmas: [0.0005, 0.0005, 0.0005, 0.01, 0.01, 0.01]
    image: {pixel_spacing: [0.0001, 0.00012], pixel_spacing_sigma: [2e-6, 3e-6], elevation_sigma: 0.0005}
  - {parent: patient_ref, child: ct, translation: [0.01, 0.02, 0.03], sigmas: [2e-4, 2e-4, 2e-4, 1e-3, 1e-3, 1e-3]}
watches:
  - {name: lesion_in_ct, target: ct, source: us_image, point: [400, 300, 0], pixel: true}
)";
}

const RigidPose kProbe{matrixFromRpy(0.2, -0.1, 0.4), Vec3(0.05, 0.0, -1.1)};

struct UsFixture {
  explicit UsFixture(double probe_sigma, const std::string& path = "")
      : session(parseSceneConfig(usScene(probe_sigma), "us scene"), path, rec) {
    session.start();
  }
  void sample(Stamp t, const RigidPose& probe = kProbe) {
    session.ingest(0, message("tracker", t, refPose()));
    session.ingest(1, message("tracker", t, probe));
  }
  Recorder rec;
  NavigationSession session;
};

}  // namespace

TEST(UltrasoundSession, APixelLookupAddsTheSpacingAndElevationErrorsAtItsPixel) {
  UsFixture f(1e-9);  // (practically) exact tracking: the pixel's own error and the chain's static edges
  f.sample(10.0);
  const double u = 400.0, v = 300.0;
  LookupRequest q;
  q.target = "ct";
  q.source = "us_image";
  q.point = Vec3(u, v, 0.0);
  q.pixel = true;
  const LookupResult px = f.session.lookup(q);
  ASSERT_TRUE(px.ok()) << px.message;
  q.pixel = false;
  q.point = Vec3(1e-4 * u, 1.2e-4 * v, 0.0);  // the same point in metres
  const LookupResult m = f.session.lookup(q);
  ASSERT_TRUE(m.ok()) << m.message;
  EXPECT_LT((px.point.point.position - m.point.point.position).norm(), 1e-15);
  // Analytic: the difference is R diag(u^2 sx_sigma^2, v^2 sy_sigma^2, elevation_sigma^2) R^T, R = R_ct_image.
  const Mat3& R = m.T_target_source.rotation();
  const Mat3 own = Vec3(u * u * 4e-12, v * v * 9e-12, 2.5e-7).asDiagonal();
  EXPECT_LT((px.point.point.covariance - m.point.point.covariance - R * own * R.transpose()).cwiseAbs().maxCoeff(), 1e-18);
  EXPECT_GT(px.point.position.bound, m.point.position.bound);
  // The pixel watch says the same.
  const SessionWatch& w = f.session.watch(0);
  ASSERT_TRUE(w.result.ok()) << w.result.message;
  EXPECT_LT((w.result.point.point.covariance - px.point.point.covariance).cwiseAbs().maxCoeff(), 1e-18);
}

TEST(UltrasoundSession, APixelPointsCovarianceMatchesMonteCarlo) {
  // The chain's errors (probe tracking, the probe calibration, the registration) and the pixel's (spacing,
  // elevation) drawn independently; the point in CT's empirical covariance against the prediction.
  UsFixture f(2e-4);
  f.sample(10.0);
  LookupRequest q{"ct", "us_image", Stamp(), Vec3(600.0, 500.0, 0.0), 0.95, true};
  const LookupResult r = f.session.lookup(q);
  ASSERT_TRUE(r.ok()) << r.message;
  const ImageSpec spec = *f.session.graph().imageSpec("us_image");
  std::mt19937 rng(17);
  std::normal_distribution<double> n(0.0, 1.0);
  const UncertainTransform& T = r.T_target_source;  // T_ct_image with its covariance (internal convention)
  Eigen::LLT<Mat6> llt(T.covariance());
  const Mat6 L = llt.matrixL();
  Mat3 S = Mat3::Zero();
  const int trials = 40000;
  for (int i = 0; i < trials; ++i) {
    Vec6 eta;
    for (int k = 0; k < 6; ++k) eta(k) = n(rng);
    eta = L * eta;
    const RigidPose Tp{T.rotation() * expSO3(eta.head<3>()), T.translation() + T.rotation() * eta.tail<3>()};
    const Vec3 q_img(600.0 * (spec.pixel_spacing.x() + spec.pixel_spacing_sigma.x() * n(rng)),
                     500.0 * (spec.pixel_spacing.y() + spec.pixel_spacing_sigma.y() * n(rng)),
                     spec.elevation_sigma * n(rng));
    const Vec3 d = Tp * q_img - r.point.point.position;
    S += d * d.transpose();
  }
  S /= trials;
  const Mat3& P = r.point.point.covariance;
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(S(k, k) / P(k, k), 1.0, 0.05) << "axis " << k;
  EXPECT_LT((S - P).norm() / P.norm(), 0.05);
}

TEST(UltrasoundSession, PixelsOnAFrameWithoutAnImageAreRefusedByName) {
  UsFixture f(1e-9);
  f.sample(10.0);
  LookupRequest q{"ct", "us_probe", Stamp(), Vec3(1, 2, 0), 0.95, true};
  LookupResult r = f.session.lookup(q);
  EXPECT_EQ(r.status, LookupStatus::InvalidArgument);
  EXPECT_NE(r.message.find("'us_probe' is not an image frame"), std::string::npos) << r.message;
  q.source = "us_image";
  q.point = Vec3(1, 2, 3);
  r = f.session.lookup(q);
  EXPECT_NE(r.message.find("z must be 0"), std::string::npos) << r.message;
  // A pixel watch needs an image source: the scene says so at load.
  try {
    parseSceneConfig("frames: [a]\nstatic_edges:\n  - {parent: a, child: b}\nwatches:\n"
                     "  - {name: w, target: a, source: b, pixel: true}\n",
                     "scene");
    ADD_FAILURE() << "accepted a pixel watch on a frame without image";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("pixel: true needs an image source frame"), std::string::npos) << e.what();
  }
}

namespace {

/// A probe sweep over a cross-wire fixed in patient_ref: per image the probe pose (tracker), the pixel it sees the
/// cross-wire at under the TRUE calibration (with pixel noise), the stamp.
struct Sweep {
  std::vector<RigidPose> probe;  // T_tracker_probe
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Stamp> stamps;
};

const RigidPose kTrueProbeImage{matrixFromRpy(1.55, 0.03, -0.02), Vec3(0.032, 0.018, -0.092)};
const Eigen::Vector2d kTrueSpacing(1.05e-4, 1.17e-4);

Sweep sweep(int n, double pixel_noise, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> px(0.0, pixel_noise);
  std::uniform_real_distribution<double> uv(100.0, 700.0), ang(-0.5, 0.5);
  const Vec3 wire_ref(0.01, -0.02, 0.05);
  const Vec3 wire = refPose() * wire_ref;  // tracker frame
  Sweep s;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d pixel(uv(rng), uv(rng));
    const Vec3 q_img(kTrueSpacing.x() * pixel.x(), kTrueSpacing.y() * pixel.y(), 0.0);
    const Mat3 R_tracker_probe = matrixFromRpy(ang(rng), ang(rng), ang(rng));
    // Place the probe so that the image point lands on the wire: t = wire - R (T_probe_image q).
    const Vec3 t = wire - R_tracker_probe * (kTrueProbeImage * q_img);
    s.probe.push_back(RigidPose{R_tracker_probe, t});
    s.pixels.push_back(pixel + Eigen::Vector2d(px(rng), px(rng)));
    s.stamps.push_back(Stamp(100.0 + 0.05 * i));
  }
  return s;
}

}  // namespace

TEST(UltrasoundSession, CalibrateByStampsStoresTheEdgeAndSpacingThatARestartKeeps) {
  TempDir dir;
  const std::string path = dir.path + "/calibration.yaml";
  const Sweep s = sweep(60, 0.5, 3);
  UsProbeReply reply;
  {
    UsFixture f(1e-9, path);
    for (std::size_t i = 0; i < s.stamps.size(); ++i) f.sample(s.stamps[i], s.probe[i]);
    UsProbeRequest req;
    req.probe_frame = "us_probe";
    req.image_frame = "us_image";
    req.reference_frame = "patient_ref";
    req.pixels = s.pixels;
    req.stamps = s.stamps;
    req.stamps.push_back(Stamp(50.0));  // before the buffer: refused by name, not used
    req.pixels.push_back(Eigen::Vector2d(1, 1));
    req.pixel_sigma = 0.5;
    req.store = true;
    reply = f.session.calibrateUsProbe(req, "/test");
    ASSERT_EQ(reply.refused.size(), 1u);
    EXPECT_NE(reply.refused[0].find("image 60"), std::string::npos) << reply.refused[0];
    EXPECT_NE(reply.refused[0].find("EXTRAPOLATION"), std::string::npos) << reply.refused[0];
    EXPECT_TRUE(reply.stored);
    EXPECT_LT((reply.result.T_probe_image.t - kTrueProbeImage.t).norm(), 1e-3);
    EXPECT_NEAR(reply.result.pixel_spacing.x() / kTrueSpacing.x(), 1.0, 0.01);
    EXPECT_NEAR(reply.result.pixel_spacing.y() / kTrueSpacing.y(), 1.0, 0.01);
    EXPECT_LE(reply.plausibility, reply.plausibility_limit);
    const std::optional<ImageSpec> spec = f.session.graph().imageSpec("us_image");
    ASSERT_TRUE(spec);
    EXPECT_EQ(spec->pixel_spacing, reply.result.pixel_spacing);
    EXPECT_DOUBLE_EQ(spec->elevation_sigma, 5e-4);  // the scene's, used by the fit and kept
  }
  // The file holds both; a new session (a restart) uses them.
  const CalibrationData file = loadCalibrationFile(path);
  ASSERT_NE(file.find("us_image"), nullptr);
  ASSERT_TRUE(file.find("us_image")->image.has_value());
  EXPECT_EQ(file.version, 3);
  UsFixture again(1e-9, path);
  const std::optional<ImageSpec> spec = again.session.graph().imageSpec("us_image");
  ASSERT_TRUE(spec);
  EXPECT_EQ(spec->pixel_spacing, reply.result.pixel_spacing);
  const LookupResult e = again.session.graph().lookup("us_probe", "us_image");
  EXPECT_LT((e.T_target_source.translation() - reply.result.T_probe_image.t).norm(), 1e-15);
}

TEST(UltrasoundSession, ImplausibleResidualsAreNotStoredUnlessForced) {
  TempDir dir;
  UsFixture f(1e-9, dir.path + "/calibration.yaml");
  const Sweep s = sweep(40, 2.0, 5);  // 2 px of noise
  UsProbeRequest req;
  req.probe_frame = "us_probe";
  req.image_frame = "us_image";
  req.reference_frame = "tracker";
  req.pixels = s.pixels;
  req.probe_poses = s.probe;
  req.pixel_sigma = 0.1;  // claims 0.1 px
  req.store = true;
  try {
    f.session.calibrateUsProbe(req, "/test");
    ADD_FAILURE() << "stored a calibration whose residuals are 20x the stated noise";
  } catch (const InvalidInputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("contradict pixel_sigma"), std::string::npos) << m;
    EXPECT_NE(m.find("chi2inv(0.999"), std::string::npos) << m;
  }
  const auto before = f.session.graph().lookup("us_probe", "us_image").T_target_source.translation();
  EXPECT_LT((before - Vec3(0.03, 0.02, -0.09)).norm(), 1e-15);  // unchanged
  req.force = true;
  const UsProbeReply forced = f.session.calibrateUsProbe(req, "/test");
  EXPECT_TRUE(forced.stored);
  EXPECT_NE(f.session.listFrames().frames.size(), 0u);
}
