// Registration and pivot calibration against a bare Eigen computation of the same estimate, same process, fixed
// seeds. scripts/run_bench.sh prints "ratio <name> <ours / peer>" from the median real time.
//
//   registration_1e5_vs_eigen_umeyama  1e5 point pairs (0.2 m cube, 0.25 mm RMS FLE). Ours: surgnav::registerPoints
//                                      with its default options: the fit, FRE and per-fiducial residuals, the FLE
//                                      estimate, the 6x6 covariance and the TRE (covariance, rms, FWM eq. 46) at 3
//                                      targets. Peer: Eigen::umeyama alone (the transform only), on the same points
//                                      already packed as 3xN matrices.
//   pivot_1e4_vs_dense_svd             1e4 tool poses about a pivot (+-35 deg, 0.25 mm noise). Ours:
//                                      surgnav::pivotCalibration with its default options (gates, 3-sigma outlier
//                                      rejection, covariance, condition number, angular spread). Peer: the stacked
//                                      3N x 6 system [R_k -I] x = -p_k built from the poses and solved by a dense
//                                      Eigen::JacobiSVD (thin U, V) — the estimate only.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "surgnav/core/pivot_calibration.h"
#include "surgnav/core/registration.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {

// ----- registration ------------------------------------------------------------------------------------------

struct RegistrationScene {
  RegistrationProblem problem;
  Eigen::Matrix3Xd moving, fixed;
  RegistrationScene() {
    std::mt19937 rng(20240611);
    std::uniform_real_distribution<double> u(-0.1, 0.1);
    const double sigma = 0.25e-3 / std::sqrt(3.0);  // 0.25 mm 3-D RMS FLE
    std::normal_distribution<double> n(0.0, sigma);
    const Mat3 R = matrixFromRpy(0.3, -0.2, 1.1);
    const Vec3 t(0.05, -0.12, 0.4);
    const int N = 100000;
    moving.resize(3, N);
    fixed.resize(3, N);
    for (int i = 0; i < N; ++i) {
      const Vec3 x(u(rng), u(rng), u(rng));
      const Vec3 y = R * x + t + Vec3(n(rng), n(rng), n(rng));
      problem.moving_points.push_back(x);
      problem.fixed_points.push_back(y);
      moving.col(i) = x;
      fixed.col(i) = y;
    }
    problem.targets = {Vec3(0.0, 0.0, 0.0), Vec3(0.15, 0.0, 0.0), Vec3(0.05, 0.1, -0.2)};
  }
};

const RegistrationScene& registrationScene() {
  static const RegistrationScene s;
  return s;
}

void registrationOurs(benchmark::State& state) {
  const RegistrationScene& s = registrationScene();
  for (auto _ : state) {
    RegistrationResult r = registerPoints(s.problem);
    benchmark::DoNotOptimize(r.targets.back().tre_rms);
    benchmark::DoNotOptimize(r.fre_rms);
  }
}

void registrationPeer(benchmark::State& state) {
  const RegistrationScene& s = registrationScene();
  for (auto _ : state) {
    Eigen::Matrix4d T = Eigen::umeyama(s.moving, s.fixed, false);
    benchmark::DoNotOptimize(T.data());
  }
}

// ----- pivot calibration -------------------------------------------------------------------------------------

std::vector<RigidPose> pivotPoses() {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-35.0 * M_PI / 180.0, 35.0 * M_PI / 180.0);
  std::normal_distribution<double> noise(0.0, 0.25e-3 / std::sqrt(3.0));
  const Vec3 tip(0.01, -0.005, -0.16);      // tool frame
  const Vec3 pivot(0.05, 0.02, -1.4);       // tracker frame
  std::vector<RigidPose> poses;
  for (int k = 0; k < 10000; ++k) {
    RigidPose p;
    p.R = matrixFromRpy(angle(rng), angle(rng), 3.0 * angle(rng));
    p.t = pivot - p.R * tip + Vec3(noise(rng), noise(rng), noise(rng));
    poses.push_back(p);
  }
  return poses;
}

const std::vector<RigidPose>& pivotScene() {
  static const std::vector<RigidPose> s = pivotPoses();
  return s;
}

void pivotOurs(benchmark::State& state) {
  const std::vector<RigidPose>& poses = pivotScene();
  for (auto _ : state) {
    PivotCalibrationResult r = pivotCalibration(poses);
    benchmark::DoNotOptimize(r.tip_offset.data());
    benchmark::DoNotOptimize(r.tip_covariance.data());
  }
}

void pivotPeer(benchmark::State& state) {
  const std::vector<RigidPose>& poses = pivotScene();
  const Eigen::Index n = static_cast<Eigen::Index>(poses.size());
  Eigen::MatrixXd A(3 * n, 6);
  Eigen::VectorXd c(3 * n);
  for (auto _ : state) {
    for (Eigen::Index k = 0; k < n; ++k) {
      A.block<3, 3>(3 * k, 0) = poses[k].R;
      A.block<3, 3>(3 * k, 3) = -Mat3::Identity();
      c.segment<3>(3 * k) = -poses[k].t;
    }
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
    Eigen::VectorXd x = svd.solve(c);
    benchmark::DoNotOptimize(x.data());
  }
}

}  // namespace

BENCHMARK(registrationOurs)->Name("registration_1e5_vs_eigen_umeyama/ours")->Unit(benchmark::kMillisecond);
BENCHMARK(registrationPeer)->Name("registration_1e5_vs_eigen_umeyama/peer")->Unit(benchmark::kMillisecond);
BENCHMARK(pivotOurs)->Name("pivot_1e4_vs_dense_svd/ours")->Unit(benchmark::kMillisecond);
BENCHMARK(pivotPeer)->Name("pivot_1e4_vs_dense_svd/peer")->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
