// The load of the node-level benchmark (scripts/run_load_bench.sh): the ten bodies of bench/load_scene.yaml at
// ~rate Hz each (default 1000), all ten sent back to back at every tick, in body order, each stamped with the
// tick's send time (header.stamp = ros::Time::now() taken just before the first message of the tick; the ROS
// clock is wall time here). ~mode:
//   pose  geometry_msgs/PoseStamped on /load/<frame>/pose (surgnav_node and the relay peer)
//   tf    one tf2_msgs/TFMessage per body on /tf (same poses, same ten messages per tick) and the scene's static
//         edges once on /tf_static (the tf2_ros::TransformListener peer)
// Runs ~warmup s, then ~duration s measured: the CPU time of ~cpu_pid (+ ~cpu_pids; utime + stime from /proc) over the measured
// ticks, per 1e5 tracker messages, optionally written as a ratio side (~cpu_json, ~cpu_ratio); every ~rss_interval s
// (0 = off) the RSS and CPU of ~cpu_pid (the soak). The measured ticks' stamps go to ~stamps_file (int64 ns, for the
// receiver's drop count); /load/done is set when finished. With ~wait_receiver, waits for /load/receiver_ready.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>

#include "load_common.h"

using namespace surgnav;
using namespace surgnav::load;

namespace {

void fillPose(geometry_msgs::Pose& p, const RigidPose& T) {
  const Quat q(T.R);
  p.position.x = T.t.x();
  p.position.y = T.t.y();
  p.position.z = T.t.z();
  p.orientation.x = q.x();
  p.orientation.y = q.y();
  p.orientation.z = q.z();
  p.orientation.w = q.w();
}

void fillTransform(geometry_msgs::Transform& m, const RigidPose& T) {
  const Quat q(T.R);
  m.translation.x = T.t.x();
  m.translation.y = T.t.y();
  m.translation.z = T.t.z();
  m.rotation.x = q.x();
  m.rotation.y = q.y();
  m.rotation.z = q.z();
  m.rotation.w = q.w();
}

}  // namespace

// One linear procedure (parameters, connections, warm-up, the timed run, the report), kept in one function so
// that it reads top to bottom as the benchmark protocol of doc/scaling.md.
int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]).rfind("--benchmark", 0) == 0) return 0;  // not a Google benchmark
  ros::init(argc, argv, "load_generator", ros::init_options::AnonymousName);
  ros::NodeHandle nh, pnh("~");
  const std::string mode = pnh.param<std::string>("mode", "pose");
  const double rate = pnh.param("rate", 1000.0);
  const double warmup = pnh.param("warmup", 5.0);
  const double duration = pnh.param("duration", 60.0);
  const int cpu_pid = pnh.param("cpu_pid", 0);
  // ~cpu_pids: more processes whose CPU is summed with ~cpu_pid's (comma-separated; the two-node run).
  std::vector<int> cpu_pids;
  if (cpu_pid > 0) cpu_pids.push_back(cpu_pid);
  {
    std::string list;
    int one = 0;
    if (pnh.getParam("cpu_pids", one)) {
      list = std::to_string(one);  // a single pid arrives as an int parameter
    } else {
      pnh.getParam("cpu_pids", list);
    }
    std::istringstream more(list);
    for (std::string p; std::getline(more, p, ',');) {
      if (!p.empty()) cpu_pids.push_back(std::stoi(p));
    }
  }
  auto cpuOf = [&cpu_pids]() {
    CpuTimes sum{0.0, 0.0};
    for (int p : cpu_pids) {
      const CpuTimes c = processCpuTimes(p);
      sum.user += c.user;
      sum.system += c.system;
    }
    return sum;
  };
  const double rss_interval = pnh.param("rss_interval", 0.0);
  const std::string label = pnh.param<std::string>("label", mode);
  const std::string cpu_json = pnh.param<std::string>("cpu_json", "");
  const std::string cpu_ratio = pnh.param<std::string>("cpu_ratio", "");
  const std::string stamps_file = pnh.param<std::string>("stamps_file", "");
  const bool wait_receiver = pnh.param("wait_receiver", false);
  const bool tf_mode = mode == "tf";
  if (!tf_mode && mode != "pose") {
    ROS_FATAL("load_generator: ~mode must be pose or tf");
    return 2;
  }
  nh.setParam("/load/done", false);

  std::vector<ros::Publisher> pubs;
  ros::Publisher tf_pub, tf_static_pub;
  if (tf_mode) {
    tf_pub = nh.advertise<tf2_msgs::TFMessage>("/tf", 1000);
    tf_static_pub = nh.advertise<tf2_msgs::TFMessage>("/tf_static", 10, /*latch=*/true);
    tf2_msgs::TFMessage statics;
    for (const StaticTf& e : staticEdges()) {
      geometry_msgs::TransformStamped ts;
      ts.header.frame_id = e.parent;
      ts.child_frame_id = e.child;
      fillTransform(ts.transform, e.T);
      statics.transforms.push_back(ts);
    }
    tf_static_pub.publish(statics);
  } else {
    for (int i = 0; i < kBodies; ++i) pubs.push_back(nh.advertise<geometry_msgs::PoseStamped>(bodyTopic(i), 1000));
  }

  // Wait for the process under test (and the receiver) to connect.
  const ros::WallTime wait_until = ros::WallTime::now() + ros::WallDuration(30.0);
  while (ros::ok() && ros::WallTime::now() < wait_until) {
    bool ready = true;
    if (tf_mode) {
      ready = tf_pub.getNumSubscribers() > 0 && tf_static_pub.getNumSubscribers() > 0;
    } else {
      for (const auto& p : pubs) ready = ready && p.getNumSubscribers() > 0;
    }
    bool receiver = !wait_receiver;
    if (wait_receiver) nh.getParam("/load/receiver_ready", receiver);
    if (ready && receiver) break;
    ros::WallDuration(0.05).sleep();
  }
  ros::WallDuration(0.5).sleep();

  std::vector<geometry_msgs::PoseStamped> poses(kBodies);
  std::vector<tf2_msgs::TFMessage> tfs(kBodies);
  for (int i = 0; i < kBodies; ++i) {
    poses[i].header.frame_id = "tracker";
    tfs[i].transforms.resize(1);
    tfs[i].transforms[0].header.frame_id = "tracker";
    tfs[i].transforms[0].child_frame_id = kBodyFrames[i];
  }

  const auto period = std::chrono::nanoseconds(static_cast<long long>(1e9 / rate));
  const long long warmup_ticks = static_cast<long long>(warmup * rate);
  const long long total_ticks = warmup_ticks + static_cast<long long>(duration * rate);
  std::vector<long long> stamps;
  stamps.reserve(static_cast<std::size_t>(total_ticks - warmup_ticks));
  CpuTimes cpu_start;
  double cpu0 = 0.0, rss_warm = -1.0, rss_last = -1.0;
  ros::WallTime wall0;
  double next_rss = 0.0, last_sample_cpu = 0.0;
  ros::WallTime last_sample_wall;
  std::vector<double> interval_cpu;  // CPU % per rss interval (the soak)
  long long late_ticks = 0;
  auto next = std::chrono::steady_clock::now();
  const double t_start = ros::Time::now().toSec();
  long long tick = 0;
  for (; tick < total_ticks && ros::ok(); ++tick) {
    if (tick == warmup_ticks) {
      cpu_start = cpuOf();
      cpu0 = cpu_start.total();
      wall0 = last_sample_wall = ros::WallTime::now();
      last_sample_cpu = cpu0;
      rss_warm = cpu_pid > 0 ? processRssMb(cpu_pid) : -1.0;
      next_rss = rss_interval;
      if (rss_interval > 0.0) std::printf("soak %s: t 0 s rss %.2f MB (after %.0f s warm-up)\n", label.c_str(), rss_warm, warmup);
    }
    next += period;
    const auto now_steady = std::chrono::steady_clock::now();
    if (now_steady < next) {
      std::this_thread::sleep_until(next);
    } else if (now_steady - next > period) {
      ++late_ticks;  // the tick is sent at once: the stamp is the real send time
    }
    const ros::Time stamp = ros::Time::now();
    const double t = stamp.toSec() - t_start;
    if (tick >= warmup_ticks) stamps.push_back(static_cast<long long>(stamp.toNSec()));
    for (int i = 0; i < kBodies; ++i) {
      const RigidPose T = bodyPose(i, t);
      if (tf_mode) {
        geometry_msgs::TransformStamped& ts = tfs[i].transforms[0];
        ts.header.stamp = stamp;
        fillTransform(ts.transform, T);
        tf_pub.publish(tfs[i]);
      } else {
        poses[i].header.stamp = stamp;
        fillPose(poses[i].pose, T);
        pubs[i].publish(poses[i]);
      }
    }
    if (rss_interval > 0.0 && tick >= warmup_ticks && cpu_pid > 0) {
      const ros::WallTime w = ros::WallTime::now();
      const double elapsed = (w - wall0).toSec();
      if (elapsed >= next_rss) {
        const double cpu = processCpuSeconds(cpu_pid);
        rss_last = processRssMb(cpu_pid);
        const double pct = 100.0 * (cpu - last_sample_cpu) / (w - last_sample_wall).toSec();
        interval_cpu.push_back(pct);
        std::printf("soak %s: t %.0f s rss %.2f MB cpu %.1f %% of a core\n", label.c_str(), elapsed, rss_last, pct);
        std::fflush(stdout);
        last_sample_cpu = cpu;
        last_sample_wall = w;
        next_rss += rss_interval;
      }
    }
  }
  const double wall = (ros::WallTime::now() - wall0).toSec();
  const CpuTimes cpu_end = cpuOf();
  const double cpu1 = cpu_end.total();
  const long long measured_ticks = static_cast<long long>(stamps.size());
  const double messages = static_cast<double>(measured_ticks) * kBodies;
  std::printf("load %s: %lld ticks of %d messages (%.0f Hz per body) in %.1f s measured after %.0f s warm-up; "
              "%lld ticks sent late (> 1 period)\n",
              label.c_str(), measured_ticks, kBodies, rate, wall, warmup, late_ticks);
  if (!cpu_pids.empty() && messages > 0) {
    const double cpu = cpu1 - cpu0;
    std::string pids;
    for (int p : cpu_pids) pids += (pids.empty() ? "" : "+") + std::to_string(p);
    std::printf("load %s: cpu of pid %s: %.2f s over %.1f s (%.1f %% of a core; user %.2f s, system %.2f s), "
                "%.3f s per 1e5 tracker messages\n",
                label.c_str(), pids.c_str(), cpu, wall, 100.0 * cpu / wall, cpu_end.user - cpu_start.user,
                cpu_end.system - cpu_start.system, 1e5 * cpu / messages);
    if (!writeRatioJson(cpu_json, cpu_ratio, 1e5 * cpu / messages)) std::printf("load: cannot write %s\n", cpu_json.c_str());
  }
  if (rss_interval > 0.0 && cpu_pid > 0) {
    rss_last = processRssMb(cpu_pid);
    std::printf("soak %s: rss %.2f MB after warm-up, %.2f MB at the end: growth %.3f MB over %.0f s\n", label.c_str(),
                rss_warm, rss_last, rss_last - rss_warm, wall);
    if (interval_cpu.size() >= 2) {
      const auto [lo, hi] = std::minmax_element(interval_cpu.begin(), interval_cpu.end());
      std::printf("soak %s: cpu per %.0f s interval: first %.1f %%, last %.1f %%, min %.1f %%, max %.1f %% of a core\n",
                  label.c_str(), rss_interval, interval_cpu.front(), interval_cpu.back(), *lo, *hi);
    }
  }
  std::fflush(stdout);
  if (!stamps_file.empty()) {
    std::ofstream f(stamps_file, std::ios::binary);
    f.write(reinterpret_cast<const char*>(stamps.data()), static_cast<std::streamsize>(stamps.size() * sizeof(long long)));
  }
  // Every tick sent, warm-up included, per body: the receiver compares it with the node's own count of received
  // messages (/diagnostics), which separates messages lost before the node from ErrorBounds lost after it.
  nh.setParam("/load/sent_per_body", static_cast<int>(tick));
  nh.setParam("/load/done", true);
  return 0;
}
