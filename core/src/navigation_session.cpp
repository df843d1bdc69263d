// The navigation session's construction, input and publishing rules (navigation_session.h). The services are in
// navigation_session_services.cpp, the waits in navigation_session_waits.cpp.
#include "surgnav/core/navigation_session.h"

#include <algorithm>

#include "surgnav/core/errors.h"
#include "surgnav/core/scene_graph.h"
#include "session_checks.h"

namespace surgnav {

NavigationSession::NavigationSession(SceneConfig scene, std::string calibration_path, SessionListener& listener,
                                     CalibrationStore::Saver saver)
    : scene_(std::move(scene)), calibration_path_(std::move(calibration_path)), listener_(listener) {
  graph_ = buildFrameGraph(scene_, /*external_clock=*/true, &chains_);
  for (const auto& chain : chains_) {
    std::vector<FrameId> frames;
    for (const std::string& link : chain->chain().linkNames()) frames.push_back(graph_->frameId(link));
    chain_frames_.push_back(std::move(frames));
  }
  for (const DeviceConfig& d : scene_.devices) devices_.push_back(std::make_unique<Device>(d));
  for (std::size_t i = 0; i < scene_.tracked_bodies.size(); ++i) {
    const TrackedBodyConfig& config = scene_.tracked_bodies[i];
    bodies_.push_back(std::make_unique<TrackedBody>(config));
    body_frames_.push_back(graph_->frameId(config.frame));
    body_device_.push_back(findDevice(config.device));  // the scene validation made every named device exist
    body_device_.back()->bodies.push_back(i);
  }
  for (std::size_t i = 0; i < scene_.kinematic_chains.size(); ++i) {
    chain_device_.push_back(findDevice(scene_.kinematic_chains[i].device));
    chain_device_.back()->chains.push_back(i);
  }
  recording_ = std::make_unique<Recording>();
  store_ = std::make_unique<CalibrationStore>(*graph_, scene_, calibration_path_, std::move(saver));
  store_->setChangeCallback([this](const std::vector<StaticEdge>& edges) { listener_.staticEdgesChanged(edges); });
  monitor_ = std::make_unique<ConsistencyMonitor>(scene_.consistency_checks);
  watches_.resize(scene_.watches.size());
  for (std::size_t i = 0; i < watches_.size(); ++i) {
    watches_[i].index = i;
    watches_[i].config = scene_.watches[i];
  }
}

NavigationSession::~NavigationSession() = default;

void NavigationSession::start() {
  for (const StaticEdge& edge : scene_.static_edges) {
    if (edge.placeholder) {
      listener_.log(LogLevel::Warn, "'" + edge.child + "' has only a placeholder edge from '" + edge.parent +
                                        "': chains through it are UNCALIBRATED until it is registered");
    }
  }
  if (calibration_path_.empty()) {
    listener_.log(LogLevel::Warn, "no calibration file: calibrations and registrations will not be persisted");
  } else {
    for (const std::string& line : store_->load()) {
      listener_.log(line.rfind("SKIPPED", 0) == 0 ? LogLevel::Error : LogLevel::Info, line);
    }
    for (const StoredDeviceClock& c : store_->deviceClocks()) {
      Device* d = findDevice(c.name);
      if (!d) {
        listener_.log(LogLevel::Warn, "stored clock of device '" + c.name + "' has no device in the scene: unused");
        continue;
      }
      d->setOffset(c.clock_offset, c.clock_offset_sigma);
      listener_.log(LogLevel::Info, "device '" + c.name + "': clock offset " + std::to_string(c.clock_offset * 1e3) +
                                        " ms (sigma " + std::to_string(c.clock_offset_sigma * 1e3) +
                                        " ms) from the calibration of " + c.provenance.date);
    }
    for (const StoredRelation& r : store_->relations()) {
      if (monitor_->find(r.name) == monitor_->size()) {
        listener_.log(LogLevel::Warn, "stored relation '" + r.name + "' has no consistency check in the scene: unused");
        continue;
      }
      monitor_->setExpected(r.name, r.relation);
      listener_.log(LogLevel::Info, "consistency check '" + r.name + "' armed with the relation captured " +
                                        r.relation.provenance.date);
    }
    const CalibrationLoadResult& loaded = store_->loadResult();
    switch (loaded.source) {
      case CalibrationSource::None:
        listener_.log(LogLevel::Info, "no calibration file yet at '" + calibration_path_ + "' (first start)");
        break;
      case CalibrationSource::Backup:
        listener_.log(LogLevel::Error, "calibration file refused (" + loaded.main_error + "); loaded the last good copy '" +
                                           loaded.path_used + "'");
        break;
      case CalibrationSource::Main:
        listener_.log(LogLevel::Info, "loaded " + std::to_string(loaded.data.entries.size()) + " calibration(s) from '" +
                                          loaded.path_used + "'");
        break;
    }
  }
  // A bound without a time model leaves out the error of a moving tool's stamp: say so, once, by device.
  for (const auto& d : devices_) {
    if ((d->bodies.empty() && d->chains.empty()) || d->timeSigma() > 0.0) continue;
    listener_.log(LogLevel::Warn, "device '" + d->name() +
                                      "' has no time model (clock_offset_sigma = stamp_jitter = 0): its bounds assume "
                                      "exact stamps and grow with nothing while its tools move (doc/time.md)");
  }
  std::vector<StaticEdge> edges;
  for (StaticEdge& e : graph_->staticEdges())
    if (!e.placeholder) edges.push_back(std::move(e));
  listener_.staticEdgesChanged(edges);
}

// ---------------------------------------------------------------------------------------------------------------
// Input

void NavigationSession::followClock(Stamp now) {
  if (now.isZero()) return;  // sim time before the first /clock
  if (graph_->setCurrentTime(now) != InsertResult::TimeJumpCleared) return;
  // A new timeline: the watches' "stamps never decrease" starts over with it.
  for (SessionWatch& w : watches_) w.gate.reset();
  const std::uint64_t jumps = graph_->timeJumps();
  if (jumps > reported_time_jumps_) {
    reported_time_jumps_ = jumps;
    listener_.log(LogLevel::Warn, "time jumped backwards (bag restart?): tracked buffers cleared, static edges kept (" +
                                      std::to_string(jumps) + " jump(s) so far)");
  }
}

SampleOutcome NavigationSession::ingest(std::size_t index, const TrackerMessage& message) {
  followClock(message.receive_time);  // a restarting bag is noticed at its first message, not at the next tick
  TrackedBody& body = *bodies_[index];
  const Device& device = *body_device_[index];
  // The device's clock, once: every rule and result from here on is in graph time.
  TrackerMessage m = message;
  m.stamp = device.toGraphTime(message.stamp);
  RigidPose T;
  const SampleOutcome outcome = body.ingest(*graph_, m, &T, device.timeSigma());
  if (outcome == SampleOutcome::Accepted) {
    pivot_.add(body.config().frame, T, m.stamp);
    record(index, m.stamp, T);
    listener_.bodySample(index, body.config(), m.stamp, T);
  }
  if (outcome == SampleOutcome::Accepted || outcome == SampleOutcome::Lost) onFramesUpdated(nullptr, body_frames_[index]);
  return outcome;
}

void NavigationSession::refuse(std::size_t index, SampleOutcome outcome, const std::string& reason) {
  bodies_[index]->refuse(outcome, reason);
}

void NavigationSession::setFitError(std::size_t index, double rms) { bodies_[index]->setFitError(rms); }

JointStateOutcome NavigationSession::ingestJointState(std::size_t index, Stamp stamp,
                                                      const std::vector<std::string>& names,
                                                      const std::vector<double>& positions, Stamp receive_time) {
  followClock(receive_time);
  KinematicChainEdges& chain = *chains_[index];
  const Device& device = *chain_device_[index];
  const JointStateOutcome outcome =
      chain.insert(*graph_, device.toGraphTime(stamp), names, positions, nullptr, device.timeSigma());
  if (outcome == JointStateOutcome::Rejected) return outcome;  // counted, named in /diagnostics
  if (outcome == JointStateOutcome::Accepted) {
    std::vector<std::pair<const ChainJoint*, RigidPose>> links;
    Stamp newest;
    if (chain.newestLinkTransforms(links, newest)) listener_.chainSample(chain, newest, links);
  }
  onFramesUpdated(&chain_frames_[index], kNoFrame);
  return outcome;
}

void NavigationSession::tick(Stamp now) {
  followClock(now);
  evaluateChecks(nullptr, kNoFrame);
  for (std::size_t i = 0; i < watches_.size(); ++i) evaluateWatch(i, false);
}

void NavigationSession::onFramesUpdated(const std::vector<FrameId>* frames, FrameId frame) {
  // First the checks: a guarded watch reflects the check of the same update.
  if (monitor_->size() > 0) evaluateChecks(frames, frame);
  auto holds = [&](const std::vector<FrameId>& path) {
    if (path.empty()) return true;  // until a chain has been walked, any update may matter
    if (!frames) return std::find(path.begin(), path.end(), frame) != path.end();
    for (FrameId f : *frames)
      if (std::find(path.begin(), path.end(), f) != path.end()) return true;
    return false;
  };
  for (std::size_t i = 0; i < watches_.size(); ++i) {
    if (watches_[i].config.mode == WatchMode::OnUpdate && holds(watches_[i].last_path)) evaluateWatch(i, true);
  }
}

void NavigationSession::evaluateWatch(std::size_t index, bool publish) {
  SessionWatch& w = watches_[index];
  const WatchConfig& c = w.config;
  if (c.pixel) {
    // The image geometry of now (a probe calibration may have replaced it).
    Vec3 point;
    Mat3 covariance;
    std::string problem;
    if (pixelPoint(c.source, c.point, point, covariance, problem)) {
      graph_->tryLookup(c.target, c.source, Stamp(), point, c.confidence, w.result, &covariance);
    } else {
      w.result.status = LookupStatus::InvalidArgument;
      w.result.message = "watch '" + c.name + "': " + problem;
      w.result.stamp = graph_->now();
    }
  } else {
    graph_->tryLookup(c.target, c.source, Stamp(), c.point, c.confidence, w.result);
  }
  LookupResult& r = w.result;
  if (r.ok()) {
    w.last_path = r.path;
    // A guarded watch is invalid while one of its consistency checks fails.
    if (const CheckState* failing = monitor_->failingGuard(c.name)) {
      r.status = LookupStatus::Inconsistent;
      r.message = failing->message;
    }
  }
  if (!w.gate.admit(r.ok(), toString(r.status), r.stamp, publish)) return;
  listener_.watchUpdated(w);
}

void NavigationSession::evaluateChecks(const std::vector<FrameId>* frames, FrameId frame) {
  const bool all = frames == nullptr && frame == kNoFrame;
  for (std::size_t i = 0; i < monitor_->size(); ++i) {
    bool affected = all;
    if (!affected && frames) {
      for (std::size_t k = 0; !affected && k < frames->size(); ++k) affected = monitor_->dependsOn(i, (*frames)[k]);
    } else if (!affected) {
      affected = monitor_->dependsOn(i, frame);
    }
    if (!affected) continue;
    const std::string previous_status = monitor_->state(i).status;
    const bool changed = monitor_->evaluate(i, *graph_);
    const CheckState& s = monitor_->state(i);
    if (changed) {
      if (s.consistent) {
        listener_.log(LogLevel::Info, "consistency check '" + s.config.name + "' is consistent again (d2 = " +
                                          std::to_string(s.discrepancy.d2) + ")");
      } else {
        listener_.log(LogLevel::Error, s.message);
      }
    }
    // On every update of its chain, and on a status change seen by the clock.
    if (all && s.status == previous_status) continue;
    listener_.checkUpdated(s);
  }
}

Device* NavigationSession::findDevice(const std::string& name) {
  for (auto& d : devices_)
    if (d->name() == name) return d.get();
  return nullptr;
}

std::size_t NavigationSession::findBody(const std::string& frame) const {
  for (std::size_t i = 0; i < bodies_.size(); ++i)
    if (bodies_[i]->config().frame == frame) return i;
  return bodies_.size();
}

// ---------------------------------------------------------------------------------------------------------------
// Health

std::vector<BodyHealth> NavigationSession::bodyHealth() const {
  const std::vector<FrameInfo> frames = graph_->listFrames();
  std::vector<BodyHealth> out;
  for (std::size_t i = 0; i < bodies_.size(); ++i) {
    BodyHealth h = bodies_[i]->health();
    h.device = body_device_[i]->name();
    const auto info = std::find_if(frames.begin(), frames.end(), [&](const FrameInfo& f) { return f.name == h.frame; });
    if (info != frames.end()) {
      h.status = info->status;
      h.age = info->newest_stamp > Stamp() ? info->age : -1.0;
    }
    const VelocityEstimate v = graph_->trackedVelocity(h.frame);
    h.speed = v.speed();
    h.angular_speed = v.V.tail<3>().norm();
    out.push_back(std::move(h));
  }
  return out;
}

std::vector<ChainHealth> NavigationSession::chainHealth() const {
  std::vector<ChainHealth> out;
  for (const auto& chain : chains_) out.push_back(chain->health(graph_->now()));
  return out;
}

CalibrationHealth NavigationSession::calibrationHealth() const {
  CalibrationHealth h;
  h.path = calibration_path_;
  const std::vector<SkippedEntry> skipped = store_->skipped();
  const bool from_backup = store_->loadResult().source == CalibrationSource::Backup;
  h.error = !skipped.empty() || from_backup || store_->auditErrors() > 0;
  h.message = !skipped.empty() ? std::to_string(skipped.size()) + " stored calibration(s) skipped (do not fit the scene)"
              : from_backup    ? "calibration file refused: running on its last good backup"
                               : (calibration_path_.empty() ? "not persisting (no calibration file)" : "ok");
  h.values.emplace_back("locked", store_->locked() ? "true" : "false");
  h.values.emplace_back("loaded from", toString(store_->loadResult().source) + " " + store_->loadResult().path_used);
  h.values.emplace_back("audit file", store_->auditPath());
  h.values.emplace_back("audit lines not written", std::to_string(store_->auditErrors()));
  h.values.emplace_back("time jumps (tracked buffers cleared)", std::to_string(graph_->timeJumps()));
  for (const SkippedEntry& s : skipped) h.values.emplace_back("skipped " + s.edge.name(), s.reason);
  return h;
}

}  // namespace surgnav
