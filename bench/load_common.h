// The node-level load benchmark's scene, shared by its tools (bench/load_*.cpp; scripts/run_load_bench.sh runs
// them): the ten bodies of bench/load_scene.yaml, their motion, the static edges and the five watches.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

#include "surgnav/core/rotation.h"
#include "surgnav/core/types.h"

namespace surgnav::load {

constexpr int kBodies = 10;
constexpr int kWatches = 5;

/// Frame names in bench/load_scene.yaml: the patient reference, five watched tools, four unwatched bodies.
inline const std::array<std::string, kBodies> kBodyFrames = {"patient_ref", "tool1", "tool2", "tool3", "tool4",
                                                            "tool5",       "body6", "body7", "body8", "body9"};
inline std::string bodyTopic(int i) { return "/load/" + kBodyFrames[i] + "/pose"; }
inline std::string relayTopic(int i) { return "/load_relay/" + kBodyFrames[i] + "/pose"; }
/// Watch k (0-based) is tool<k+1>_tip in ct: chain ct <- patient_ref <- tracker -> tool<k+1> -> tool<k+1>_tip.
inline std::string watchName(int k) { return "tool" + std::to_string(k + 1) + "_tip_in_ct"; }
inline std::string watchSource(int k) { return "tool" + std::to_string(k + 1) + "_tip"; }
inline const std::string kWatchTarget = "ct";
/// The body whose message completes watch k's chain at a tick (bodies are sent in index order).
inline int watchBody(int k) { return k + 1; }

/// T_tracker_body of body i at time t (s): a slow motion about 1.5 m from the camera.
inline RigidPose bodyPose(int i, double t) {
  const double a = 0.1 * i;
  return RigidPose{matrixFromRpy(0.1 + a + 0.05 * std::sin(t + i), -0.2 + 0.05 * std::cos(0.7 * t + i),
                                 0.3 + a + 0.1 * std::sin(0.3 * t)),
                   Vec3(-0.25 + 0.05 * i, -0.02 + 0.01 * std::sin(t + 0.5 * i), -1.5 + 0.01 * std::cos(t))};
}

/// The static edges of the scene (for /tf_static in the tf2 run): patient_ref -> ct, tool<k> -> tool<k>_tip.
struct StaticTf {
  std::string parent, child;
  RigidPose T;
};
inline std::array<StaticTf, 1 + kWatches> staticEdges() {
  std::array<StaticTf, 1 + kWatches> e;
  e[0] = {"patient_ref", "ct", RigidPose{matrixFromRpy(0.02, 0.01, -0.03), Vec3(-0.10, 0.08, 0.02)}};
  for (int k = 0; k < kWatches; ++k) {
    e[1 + k] = {"tool" + std::to_string(k + 1), watchSource(k), RigidPose{Mat3::Identity(), Vec3(0.0, 0.0, -0.16)}};
  }
  return e;
}

/// CPU seconds of a process, from /proc/<pid>/stat (utime, stime); both -1 when unreadable.
struct CpuTimes {
  double user = -1.0, system = -1.0;
  double total() const { return user + system; }
};
inline CpuTimes processCpuTimes(int pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  if (!std::getline(f, line)) return {};
  const std::size_t close = line.rfind(')');  // the command name may hold spaces
  if (close == std::string::npos) return {};
  std::istringstream s(line.substr(close + 2));
  std::string field;
  unsigned long long utime = 0, stime = 0;
  for (int k = 3; k <= 15 && s >> field; ++k) {  // field 3 is the state
    if (k == 14) utime = std::stoull(field);
    if (k == 15) stime = std::stoull(field);
  }
  const double hz = static_cast<double>(sysconf(_SC_CLK_TCK));
  return CpuTimes{static_cast<double>(utime) / hz, static_cast<double>(stime) / hz};
}
/// utime + stime of a process (s); -1 when unreadable.
inline double processCpuSeconds(int pid) {
  const CpuTimes c = processCpuTimes(pid);
  return c.user < 0.0 ? -1.0 : c.total();
}

/// Resident set size of a process (MB), from /proc/<pid>/statm; -1 when unreadable.
inline double processRssMb(int pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/statm");
  unsigned long long size = 0, resident = 0;
  if (!(f >> size >> resident)) return -1.0;
  return static_cast<double>(resident) * static_cast<double>(sysconf(_SC_PAGESIZE)) / (1024.0 * 1024.0);
}

/// One Google-Benchmark-style JSON result that scripts/bench_ratios.py pairs ("<ratio>/ours", "<ratio>/peer").
inline bool writeRatioJson(const std::string& path, const std::string& name, double value) {
  if (path.empty() || name.empty()) return true;
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) return false;
  std::fprintf(f, "{\"benchmarks\": [{\"name\": \"%s\", \"run_name\": \"%s\", \"run_type\": \"iteration\", "
                  "\"real_time\": %.9g}]}\n", name.c_str(), name.c_str(), value);
  std::fclose(f);
  return true;
}

}  // namespace surgnav::load
