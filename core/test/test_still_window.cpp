// The still window of collect_point (still_window.h) and the live pivot collection (PivotCollector).
#include <gtest/gtest.h>

#include <random>

#include "surgnav/core/errors.h"
#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/rotation.h"
#include "surgnav/core/still_window.h"

using namespace surgnav;

TEST(StillWindow, CompletesAfterTheDurationOfStillSamplesAndAverages) {
  StillWindow w(1.0, 0.5e-3);
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 0.05e-3);
  const Mat3 C = Mat3::Identity() * 1e-8;
  Vec3 sum = Vec3::Zero();
  int n = 0;
  bool complete = false;
  for (int k = 0; k <= 100 && !complete; ++k) {
    const Vec3 x = Vec3(0.1, 0.2, 0.3) + Vec3(g(rng), g(rng), g(rng));
    complete = w.add(0.01 * k, x, C);
    sum += x;
    ++n;
  }
  ASSERT_TRUE(complete);
  const StillWindow::Average a = w.average();
  EXPECT_EQ(a.samples, static_cast<std::size_t>(n));
  EXPECT_NEAR(a.last_stamp - a.first_stamp, 1.0, 1e-9);
  EXPECT_LT((a.mean - sum / n).norm(), 1e-15);
  // The per-sample covariance is kept whole; the scatter of the mean is added: C + S / n with S the sample
  // covariance (computed here from the samples themselves).
  Mat3 S = Mat3::Zero();
  std::mt19937 again(3);
  std::normal_distribution<double> g2(0.0, 0.05e-3);
  for (int k = 0; k < n; ++k) {
    const Vec3 x = Vec3(0.1, 0.2, 0.3) + Vec3(g2(again), g2(again), g2(again));
    S += (x - a.mean) * (x - a.mean).transpose();
  }
  S /= (n - 1.0);
  EXPECT_LT((a.covariance - (C + S / n)).norm(), 1e-12 * C.norm());
  EXPECT_GT((S / n).norm(), 1e-3 * C.norm());  // the scatter term is large enough to be seen
}

TEST(StillWindow, AveragedTransformsCarryTheScatterOfTheirMean) {
  // Exact samples (zero covariance) scattered about a mean: the average's covariance is the scatter alone, S / n
  // (translation block, message convention; the rotations are equal, so the rotation block is zero).
  const std::vector<Vec3> t = {Vec3(0.1, 0.2, 0.3), Vec3(0.1012, 0.1995, 0.3003), Vec3(0.0991, 0.2004, 0.2998),
                               Vec3(0.1004, 0.2011, 0.3009), Vec3(0.0997, 0.1990, 0.2994)};
  const Mat3 R = matrixFromRpy(0.3, -0.2, 0.9);
  std::vector<UncertainTransform> samples;
  Vec3 mean = Vec3::Zero();
  for (const Vec3& x : t) {
    samples.push_back(UncertainTransform(R, x));
    mean += x / static_cast<double>(t.size());
  }
  Mat3 S = Mat3::Zero();
  for (const Vec3& x : t) S += (x - mean) * (x - mean).transpose();
  S /= (t.size() - 1.0);
  const TransformAverage a = averageTransforms(samples);
  const Mat6 C = a.mean.messageCovariance();
  EXPECT_LT(((C.topLeftCorner<3, 3>() - S / static_cast<double>(t.size())).norm()), 1e-9 * S.norm());
  EXPECT_LT((C.bottomRightCorner<3, 3>().norm()), 1e-20);
  EXPECT_LT((a.mean.translation() - mean).norm(), 1e-15);
}

TEST(StillWindow, MotionBreaksTheWindowAndResetStartsOver) {
  StillWindow w(0.5, 0.5e-3);
  for (int k = 0; k < 40; ++k) w.add(0.01 * k, Vec3(0.001 * k, 0, 0), Mat3::Zero());  // 1 mm per sample
  EXPECT_FALSE(w.complete());
  EXPECT_LE(w.size(), 1u);
  for (int k = 40; k < 100; ++k) w.add(0.01 * k, Vec3(0.04, 0, 0), Mat3::Zero());
  EXPECT_TRUE(w.complete());
  w.reset();
  EXPECT_FALSE(w.complete());
  EXPECT_THROW(w.average(), InvalidInputError);
  EXPECT_THROW(StillWindow(0.0, 1e-3), InvalidInputError);
  EXPECT_THROW(StillWindow(1.0, -1.0), InvalidInputError);
}

TEST(PivotCollector, CollectsOnlyItsToolBetweenStartAndStop) {
  PivotCollector c(3);
  c.add("pointer", RigidPose{});  // not running: ignored
  EXPECT_THROW(c.snapshot("pointer"), InvalidInputError);
  c.start("pointer");
  EXPECT_THROW(c.start("probe"), InvalidInputError);
  for (int k = 0; k < 5; ++k) c.add("pointer", RigidPose{Mat3::Identity(), Vec3(k, 0, 0)});
  c.add("probe", RigidPose{});
  EXPECT_EQ(c.snapshot("pointer").size(), 3u);  // capped: the oldest dropped
  EXPECT_EQ(c.dropped(), 2u);
  EXPECT_THROW(c.stop("probe"), InvalidInputError);
  const std::vector<RigidPose> poses = c.stop("pointer");
  ASSERT_EQ(poses.size(), 3u);
  EXPECT_EQ(poses.front().t.x(), 2.0);
  EXPECT_FALSE(c.running());
}

TEST(PivotCollector, ACollectionNobodyStopsStopsItselfAndKeepsWhatItHolds) {
  // Started and forgotten: at 1 kHz the poses stop at max_duration (here 2 s), the ring keeps the newest max_poses.
  PivotCollector c(1000, 2.0);
  c.start("pointer");
  for (int k = 0; k <= 5000; ++k) c.add("pointer", RigidPose{Mat3::Identity(), Vec3(k, 0, 0)}, Stamp(100.0 + 1e-3 * k));
  EXPECT_TRUE(c.expired());
  EXPECT_FALSE(c.running());
  const std::vector<RigidPose> held = c.snapshot("pointer");
  ASSERT_EQ(held.size(), 1000u);
  EXPECT_EQ(held.back().t.x(), 2000.0);  // the last pose within 2 s of the first
  EXPECT_EQ(held.front().t.x(), 1001.0);
  EXPECT_EQ(c.dropped(), 1001u);
  EXPECT_EQ(c.stop("pointer").size(), 1000u);
  EXPECT_FALSE(c.expired());
  EXPECT_THROW(c.stop("pointer"), InvalidInputError);  // stopped: nothing runs any more
}

TEST(TransformAverage, MeanCovarianceAndSpreadOfASampledRelation) {
  // Samples of one relation with zero-mean perturbations (message convention): the mean is the truth to within
  // the perturbations, the covariance is the per-sample one plus the scatter of the mean, the spreads are RMS.
  const Mat3 R = expSO3(Vec3(0.2, -0.4, 0.9));
  const Vec3 t(0.1, -0.05, 0.3);
  const Mat6 C = Mat6::Identity() * 1e-8;
  std::vector<UncertainTransform> samples;
  for (int k = 0; k < 4; ++k) {
    const double s = (k % 2 ? 1.0 : -1.0) * 1e-4;
    const Vec3 dt(s, 0.0, 0.0), dth(0.0, 0.0, s);
    samples.push_back(UncertainTransform::fromMessage(expSO3(dth) * R, t + dt, C));
  }
  const TransformAverage a = averageTransforms(samples);
  EXPECT_EQ(a.samples, 4u);
  EXPECT_LT((a.mean.translation() - t).norm(), 1e-15);
  EXPECT_LT(rotationAngleBetween(a.mean.rotation(), R), 1e-12);
  EXPECT_NEAR(a.translation_spread, 1e-4, 1e-12);
  EXPECT_NEAR(a.rotation_spread, 1e-4, 1e-9);
  // dx scatter: sample variance (1e-4)^2 * 4/3, divided by n = 4.
  EXPECT_NEAR(a.mean.messageCovariance()(0, 0), 1e-8 + (1e-8 * 4.0 / 3.0) / 4.0, 1e-18);
  EXPECT_NEAR(a.mean.messageCovariance()(1, 1), 1e-8, 1e-18);
  EXPECT_THROW(averageTransforms({samples[0]}), InvalidInputError);
}
