// The receiving end of the node-level load benchmark (scripts/run_load_bench.sh). ~mode:
//   error_bounds  subscribes ~topic (surgnav/ErrorBound, the node's ~error_bounds); one stream per watch name
//                 (~watches: their indices, default "0,1,2,3,4"), and /diagnostics (of ~node, default any) for
//                 the node's own count of received tracker messages: input losses vs ~/load/sent_per_body
//   relay         subscribes the relay peer's /load_relay/tool<k>/pose, k = 1..5 (the bodies that complete the
//                 watches' chains at each tick, load_common.h), one stream per topic
// Latency of a message = its receipt time (ros::Time::now(), wall clock) - its header stamp (the tick's send time;
// an ErrorBound carries the stamp of the samples it was computed from). When the generator sets /load/done, every
// stream is compared with the generator's measured ticks (~stamps_file): expected, received, dropped (a tick with
// no message), out of order (a stamp not newer than the stream's previous one), invalid (ErrorBound.valid false)
// and unexpected (a stamp that is no tick); latency p50 / p99 / max over the measured ticks. ~json / ~ratio: the
// p99 (us) as one side of a ratio (scripts/bench_ratios.py).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <vector>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>

#include "load_common.h"
#include "surgnav/ErrorBound.h"

using namespace surgnav::load;

namespace {

struct Record {
  long long stamp_ns;
  long long latency_ns;
  int stream;
  bool valid;
};

std::mutex g_mutex;  // the spinner thread appends, main reads at the end
std::vector<Record> g_records;
std::vector<std::pair<long long, std::string>> g_invalid;  // invalid ErrorBounds: stamp, status and message
std::map<std::string, long long> g_node_received;         // the node's /diagnostics: body frame -> messages received

// "surgnav: <frame>" statuses carry the body's cumulative "received" count; only those of ~node when it is set
// (two nodes publish on /diagnostics in the two-node run).
void recordDiagnostics(const ros::MessageEvent<diagnostic_msgs::DiagnosticArray const>& event, const std::string& node) {
  if (!node.empty() && event.getPublisherName() != node) return;
  const diagnostic_msgs::DiagnosticArray& a = *event.getMessage();
  std::lock_guard<std::mutex> lock(g_mutex);
  for (const auto& status : a.status) {
    if (status.name.rfind("surgnav: ", 0) != 0) continue;
    for (const auto& kv : status.values) {
      if (kv.key == "received") g_node_received[status.name.substr(9)] = std::atoll(kv.value.c_str());
    }
  }
}

void record(int stream, const ros::Time& stamp, bool valid) {
  const ros::Time now = ros::Time::now();
  std::lock_guard<std::mutex> lock(g_mutex);
  g_records.push_back(Record{static_cast<long long>(stamp.toNSec()), static_cast<long long>((now - stamp).toNSec()),
                             stream, valid});
}

double percentile(const std::vector<long long>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  const std::size_t k = std::min(sorted.size() - 1, static_cast<std::size_t>(std::ceil(p * sorted.size())) - (p > 0 ? 1 : 0));
  return static_cast<double>(sorted[k]);
}

}  // namespace

// One linear procedure (parameters, connections, warm-up, the timed run, the report), kept in one function so
// that it reads top to bottom as the benchmark protocol of doc/scaling.md.
int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]).rfind("--benchmark", 0) == 0) return 0;  // not a Google benchmark
  ros::init(argc, argv, "load_receiver", ros::init_options::AnonymousName);
  ros::NodeHandle nh, pnh("~");
  const std::string mode = pnh.param<std::string>("mode", "error_bounds");
  const std::string label = pnh.param<std::string>("label", mode);
  const std::string topic = pnh.param<std::string>("topic", "/surgnav_load/error_bounds");
  const std::string stamps_file = pnh.param<std::string>("stamps_file", "");
  const std::string json = pnh.param<std::string>("json", "");
  const std::string ratio = pnh.param<std::string>("ratio", "");
  const double expected_duration = pnh.param("expected_duration", 120.0);
  // ~ready_param: set true once subscribed (the generator waits for /load/receiver_ready; a second receiver in
  // the two-node run uses its own, which the script waits for).
  const std::string ready_param = pnh.param<std::string>("ready_param", "/load/receiver_ready");
  nh.setParam(ready_param, false);
  g_records.reserve(static_cast<std::size_t>((expected_duration + 30.0) * 1000.0 * kWatches));

  const auto hints = ros::TransportHints().tcpNoDelay();
  std::vector<ros::Subscriber> subs;
  std::vector<std::string> names;
  if (mode == "error_bounds") {
    // ~watches: the watch indices (0-based, comma-separated) the node under test has; default all five.
    std::istringstream watches(pnh.param<std::string>("watches", "0,1,2,3,4"));
    for (std::string k; std::getline(watches, k, ',');) names.push_back(watchName(std::stoi(k)));
    subs.push_back(nh.subscribe<surgnav::ErrorBound>(
        topic, 10000,
        [&names](const surgnav::ErrorBound::ConstPtr& m) {
          int stream = -1;
          for (std::size_t k = 0; k < names.size(); ++k) {
            if (m->name == names[k]) stream = static_cast<int>(k);
          }
          if (stream >= 0) record(stream, m->header.stamp, m->valid);
          if (!m->valid) {
            std::lock_guard<std::mutex> lock(g_mutex);
            if (g_invalid.size() < 100000) {
              g_invalid.emplace_back(static_cast<long long>(m->header.stamp.toNSec()), m->name + ": " + m->status + " " + m->message);
            }
          }
        },
        ros::VoidConstPtr(), hints));
    const std::string node = pnh.param<std::string>("node", "");
    subs.push_back(nh.subscribe<diagnostic_msgs::DiagnosticArray>(
        "/diagnostics", 100,
        boost::function<void(const ros::MessageEvent<diagnostic_msgs::DiagnosticArray const>&)>(
            [node](const ros::MessageEvent<diagnostic_msgs::DiagnosticArray const>& e) { recordDiagnostics(e, node); }),
        ros::VoidConstPtr(), hints));
  } else if (mode == "relay") {
    for (int k = 0; k < kWatches; ++k) {
      names.push_back(relayTopic(watchBody(k)));
      subs.push_back(nh.subscribe<geometry_msgs::PoseStamped>(
          names.back(), 10000, [k](const geometry_msgs::PoseStamped::ConstPtr& m) { record(k, m->header.stamp, true); },
          ros::VoidConstPtr(), hints));
    }
  } else {
    ROS_FATAL("load_receiver: ~mode must be error_bounds or relay");
    return 2;
  }
  ros::AsyncSpinner spinner(1);
  spinner.start();
  // Ready once every subscription has its publisher.
  const ros::WallTime give_up = ros::WallTime::now() + ros::WallDuration(30.0);
  while (ros::ok() && ros::WallTime::now() < give_up) {
    bool connected = true;
    for (const auto& s : subs) connected = connected && (s.getNumPublishers() > 0 || s.getTopic() == "/diagnostics");
    if (connected) break;
    ros::WallDuration(0.05).sleep();
  }
  nh.setParam(ready_param, true);
  bool done = false;
  while (ros::ok() && !done) {
    ros::WallDuration(0.2).sleep();
    nh.getParam("/load/done", done);
  }
  ros::WallDuration(1.5).sleep();  // stragglers, and one more /diagnostics (1 Hz) after the last message
  spinner.stop();
  int sent_per_body = 0;
  nh.getParam("/load/sent_per_body", sent_per_body);

  std::vector<long long> ticks;
  {
    std::ifstream f(stamps_file, std::ios::binary);
    long long v;
    while (f.read(reinterpret_cast<char*>(&v), sizeof v)) ticks.push_back(v);
  }
  if (ticks.empty()) {
    std::printf("latency %s: no measured ticks (stamps file '%s')\n", label.c_str(), stamps_file.c_str());
    return 1;
  }
  std::lock_guard<std::mutex> lock(g_mutex);
  // A message belongs to the tick whose stamp is nearest: the node's double-seconds stamps round to ~0.12 us.
  constexpr long long kMatch = 1000;  // ns
  const long long first = ticks.front() - kMatch, last = ticks.back() + kMatch;
  std::vector<std::vector<char>> seen(names.size(), std::vector<char>(ticks.size(), 0));
  std::vector<long long> previous(names.size(), -1);
  std::vector<long long> out_of_order(names.size(), 0), invalid(names.size(), 0), unexpected(names.size(), 0),
      received(names.size(), 0);
  std::vector<long long> latencies;
  latencies.reserve(g_records.size());
  for (const Record& r : g_records) {
    if (r.stamp_ns < first || r.stamp_ns > last) continue;  // warm-up, or the node's clock after the end
    const std::size_t s = static_cast<std::size_t>(r.stream);
    ++received[s];
    if (!r.valid) ++invalid[s];
    if (previous[s] >= 0 && r.stamp_ns <= previous[s]) ++out_of_order[s];
    previous[s] = std::max(previous[s], r.stamp_ns);
    // The nearest tick (ticks sent late go out back to back, a few tens of us apart).
    auto it = std::lower_bound(ticks.begin(), ticks.end(), r.stamp_ns);
    if (it == ticks.end() || (it != ticks.begin() && r.stamp_ns - *(it - 1) < *it - r.stamp_ns)) --it;
    if (std::llabs(*it - r.stamp_ns) <= kMatch) {
      seen[s][static_cast<std::size_t>(it - ticks.begin())] = 1;
      latencies.push_back(r.latency_ns);
    } else {
      ++unexpected[s];
    }
  }
  long long total_dropped = 0, total_ooo = 0, total_invalid = 0, total_unexpected = 0;
  for (std::size_t s = 0; s < names.size(); ++s) {
    const long long got = std::count(seen[s].begin(), seen[s].end(), 1);
    const long long dropped = static_cast<long long>(ticks.size()) - got;
    total_dropped += dropped;
    total_ooo += out_of_order[s];
    total_invalid += invalid[s];
    total_unexpected += unexpected[s];
    std::printf("latency %s: %-28s expected %zu received %lld dropped %lld out_of_order %lld invalid %lld unexpected %lld\n",
                label.c_str(), names[s].c_str(), ticks.size(), received[s], dropped, out_of_order[s], invalid[s],
                unexpected[s]);
  }
  std::sort(latencies.begin(), latencies.end());
  const double p50 = percentile(latencies, 0.50) / 1e3, p99 = percentile(latencies, 0.99) / 1e3,
               max = latencies.empty() ? 0.0 : static_cast<double>(latencies.back()) / 1e3;
  std::printf("latency %s: %zu messages: p50 %.1f us, p99 %.1f us, max %.1f us; dropped %lld, out of order %lld, "
              "invalid %lld, unexpected %lld\n",
              label.c_str(), latencies.size(), p50, p99, max, total_dropped, total_ooo, total_invalid, total_unexpected);
  int shown = 0;
  for (const auto& [stamp, text] : g_invalid) {
    if (stamp < first || stamp > last || ++shown > 3) continue;
    std::printf("latency %s: invalid at +%.3f s: %s\n", label.c_str(), (stamp - ticks.front()) * 1e-9, text.c_str());
  }
  // Where messages were lost: before the node (its subscriber queues, the transport) or after it.
  if (mode == "error_bounds") {
    long long input_lost = 0, bodies = 0;
    for (int i = 0; i < kBodies; ++i) {
      const auto it = g_node_received.find(kBodyFrames[i]);
      if (it == g_node_received.end()) continue;
      ++bodies;
      input_lost += std::max(0LL, sent_per_body - it->second);
    }
    std::printf("latency %s: node input: %lld of %lld sent tracker messages (%lld bodies, warm-up included) not "
                "received by the node%s\n",
                label.c_str(), input_lost, static_cast<long long>(sent_per_body) * bodies, bodies,
                bodies > 0 ? "" : " (no /diagnostics from the node)");
  }
  std::fflush(stdout);
  if (!writeRatioJson(json, ratio, p99)) std::printf("latency: cannot write %s\n", json.c_str());
  return 0;
}
