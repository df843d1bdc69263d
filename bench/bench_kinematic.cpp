// The probe-holding arm (config/urdf/surgnav_arm6.urdf, base_link -> probe_tip: 6 revolute and 3 fixed joints,
// every joint with reading and origin errors: 15 error sources): the chain transform with covariance and
// worst-case sources plus pointErrorReport at the probe tip, against KDL's ChainFkSolverPos_recursive bare
// forward kinematics of the same chain in the same run (KDL computes no uncertainty). Both sides cycle through
// the same 64 random joint vectors (KDL caches a joint's rotation while its value does not change).
// Reported by scripts/run_bench.sh as "ratio kinematic_chain_vs_kdl_fk <ours / kdl>".
// kinematic_lookup_vs_kdl_fk: the same through the frame graph, as the node answers it: the probe tip in the
// tracker (a base registration edge, then the 9 joint edges evaluated from the buffer of joint readings at one of
// 64 reading stamps, composed with covariance and worst-case sources, point report), memo off.
#include <benchmark/benchmark.h>

#include <memory>
#include <random>
#include <vector>

#include "surgnav/core/error_bounds.h"
#include "surgnav/core/kinematic_chain.h"
#include "surgnav/core/kinematic_edges.h"

#include "../core/test/kinematic_test_helpers.h"  // the KDL chain built from the parsed joints

using namespace surgnav;

namespace {

constexpr std::size_t kJointVectors = 64;

KinematicChain arm() {
  KinematicChain chain =
      KinematicChain::fromUrdfFile(test::urdfPath("config/urdf/surgnav_arm6.urdf"), "base_link", "probe_tip");
  for (const ChainJoint& j : chain.joints()) {
    JointErrorModel e;
    if (j.movable()) e.sigma_position = 2e-4;  // rad
    e.sigma_origin << 1e-4, 1e-4, 1e-4, 2e-4, 2e-4, 2e-4;  // m, rad
    chain.setJointError(j.name, e);
  }
  return chain;
}

std::vector<Eigen::VectorXd> jointVectors(std::size_t dof) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  std::vector<Eigen::VectorXd> qs(kJointVectors, Eigen::VectorXd(dof));
  for (Eigen::VectorXd& q : qs) {
    for (Eigen::Index k = 0; k < q.size(); ++k) q[k] = u(rng);
  }
  return qs;
}

void ours(benchmark::State& state) {
  const KinematicChain chain = arm();
  const std::vector<Eigen::VectorXd> qs = jointVectors(chain.dof());
  std::size_t i = 0;
  for (auto _ : state) {
    const UncertainTransform T_base_tip = chain.transform(qs[i++ % kJointVectors]);
    const PointErrorReport report = pointErrorReport(T_base_tip, Vec3::Zero(), 0.95);
    benchmark::DoNotOptimize(report);
  }
}

void peer(benchmark::State& state) {
  const KinematicChain chain = arm();
  const KDL::Chain kdl = test::kdlChain(chain);
  KDL::ChainFkSolverPos_recursive solver(kdl);
  std::vector<KDL::JntArray> qs;
  for (const Eigen::VectorXd& q : jointVectors(chain.dof())) {
    KDL::JntArray a(chain.dof());
    a.data = q;
    qs.push_back(a);
  }
  std::size_t i = 0;
  KDL::Frame F_base_tip;
  for (auto _ : state) {
    solver.JntToCart(qs[i++ % kJointVectors], F_base_tip);
    benchmark::DoNotOptimize(F_base_tip);
  }
}

void oursThroughTheGraph(benchmark::State& state) {
  KinematicChainConfig config;
  config.name = "arm";
  config.parent = "tracker";
  config.root_link = "base_link";
  config.tip_link = "probe_tip";
  config.chain = std::make_shared<const KinematicChain>(arm());
  FrameGraphConfig graph_config;
  graph_config.memoize_lookups = false;
  FrameGraph graph(graph_config);
  graph.addStatic(StaticEdge::measured("tracker", "base_link", expSO3(Vec3(0.0, 0.0, 1.2)), Vec3(0.5, -0.2, -1.0), Mat6::Identity() * 1e-8));
  BufferRules rules;
  rules.max_age = 1e6;
  auto edges = std::make_shared<KinematicChainEdges>(config, rules);
  edges->attach(graph);
  const std::vector<Eigen::VectorXd> qs = jointVectors(config.chain->dof());
  const std::vector<std::string>& names = config.chain->movableJointNames();
  for (std::size_t k = 0; k < kJointVectors; ++k) {
    edges->insert(graph, 1.0 + 0.01 * k, names, std::vector<double>(qs[k].data(), qs[k].data() + qs[k].size()));
  }
  LookupResult r;
  std::size_t i = 0;
  for (auto _ : state) {
    graph.tryLookup("tracker", "probe_tip", 1.0 + 0.01 * (i++ % kJointVectors), Vec3::Zero(), 0.95, r);
    benchmark::DoNotOptimize(r);
  }
  if (!r.ok()) state.SkipWithError(r.message.c_str());
}

}  // namespace

BENCHMARK(oursThroughTheGraph)->Name("kinematic_lookup_vs_kdl_fk/ours");
BENCHMARK(peer)->Name("kinematic_lookup_vs_kdl_fk/peer");
BENCHMARK(ours)->Name("kinematic_chain_vs_kdl_fk/ours");
BENCHMARK(peer)->Name("kinematic_chain_vs_kdl_fk/peer");

BENCHMARK_MAIN();
