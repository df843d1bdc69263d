// lookup round trip through ROS: 10 000 persistent calls of /surgnav/lookup against a trivial echo service of
// the same type (/surgnav_echo/lookup) in the same run. scripts/run_bench.sh starts a ROS master on a free
// port, surgnav_node (default scene) and the echo service; without a master this benchmark skips.
// Also prints p50 / p99 per side.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include <ros/ros.h>

#include "surgnav/LookupPose.h"

namespace {

bool g_ready = false;

void roundTrips(benchmark::State& state, const char* service) {
  if (!g_ready) {
    state.SkipWithError("no ROS master / services (run through scripts/run_bench.sh)");
    return;
  }
  ros::NodeHandle nh;
  ros::ServiceClient client = nh.serviceClient<surgnav::LookupPose>(service, true /* persistent */);
  surgnav::LookupPose srv;
  srv.request.target_frame = "pointer";
  srv.request.source_frame = "pointer_tip";  // a static chain of the default scene: a valid answer
  std::vector<double> us;
  us.reserve(10000);
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    if (!client.call(srv) || !srv.response.success) {
      state.SkipWithError(("call failed: " + srv.response.message).c_str());
      return;
    }
    us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(us.begin(), us.end());
  state.counters["p50_us"] = us[us.size() / 2];
  state.counters["p99_us"] = us[std::min(us.size() - 1, us.size() * 99 / 100)];
  std::printf("%s: p50 %.1f us, p99 %.1f us over %zu calls\n", service, us[us.size() / 2],
              us[std::min(us.size() - 1, us.size() * 99 / 100)], us.size());
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "bench_lookup_service", ros::init_options::AnonymousName | ros::init_options::NoSigintHandler);
  g_ready = ros::master::check() && ros::service::waitForService("/surgnav/lookup", ros::Duration(10.0)) &&
            ros::service::waitForService("/surgnav_echo/lookup", ros::Duration(10.0));
  benchmark::RegisterBenchmark("lookup_service_vs_echo/ours", roundTrips, "/surgnav/lookup")->Iterations(10000)->UseRealTime();
  benchmark::RegisterBenchmark("lookup_service_vs_echo/peer", roundTrips, "/surgnav_echo/lookup")->Iterations(10000)->UseRealTime();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
