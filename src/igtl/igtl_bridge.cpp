// surgnav_igtl_bridge's ROS glue (see igtl_bridge.h). Callbacks run on one spinner thread; only onPoints
// runs on a server thread, and it touches nothing but a publisher (thread-safe in roscpp) and constants.
// Every callback catches what it throws: an exception out of ros::spin would end the bridge.
#include "surgnav/igtl/igtl_bridge.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>

#include <Eigen/Geometry>

#include "surgnav/IgtlPoints.h"
#include "surgnav/core/errors.h"
#include "surgnav/igtl/igtl_wire.h"
#include "surgnav/ros/conversions_geometry.h"

namespace surgnav {

namespace {

IgtlRigid toRigid(const geometry_msgs::Transform& T) {
  const Eigen::Quaterniond q(T.rotation.w, T.rotation.x, T.rotation.y, T.rotation.z);
  const Eigen::Matrix3d R = q.normalized().toRotationMatrix();
  IgtlRigid out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.rotation[3 * r + c] = R(r, c);
  out.translation = {{T.translation.x, T.translation.y, T.translation.z}};
  return out;
}

bool allFinite(const geometry_msgs::Transform& T) {
  return std::isfinite(T.translation.x) && std::isfinite(T.translation.y) && std::isfinite(T.translation.z) &&
         std::isfinite(T.rotation.x) && std::isfinite(T.rotation.y) && std::isfinite(T.rotation.z) &&
         std::isfinite(T.rotation.w);
}

bool same(const geometry_msgs::Transform& a, const geometry_msgs::Transform& b) {
  return a.translation.x == b.translation.x && a.translation.y == b.translation.y &&
         a.translation.z == b.translation.z && a.rotation.x == b.rotation.x && a.rotation.y == b.rotation.y &&
         a.rotation.z == b.rotation.z && a.rotation.w == b.rotation.w;
}

std::string stripSlash(const std::string& frame) { return !frame.empty() && frame[0] == '/' ? frame.substr(1) : frame; }

}  // namespace

std::string igtlCamelCase(const std::string& frame) {
  std::string out;
  bool start = true;
  for (const char ch : stripSlash(frame)) {
    if (ch == '_' || ch == '/' || ch == '-' || ch == '.') {
      start = true;
      continue;
    }
    out += start ? static_cast<char>(std::toupper(static_cast<unsigned char>(ch))) : ch;
    start = false;
  }
  return out;
}

std::string igtlWatchDeviceName(const WatchConfig& watch) {
  if (!watch.igtl_name.empty()) return watch.igtl_name;
  const std::string name = igtlCamelCase(watch.source) + "To" + igtlCamelCase(watch.target);
  if (name.size() > kMaxIgtlNameLength) {
    throw ConfigError("watch '" + watch.name + "': the default OpenIGTLink device name '" + name + "' has " +
                      std::to_string(name.size()) + " characters (max " + std::to_string(kMaxIgtlNameLength) +
                      "): set igtl_name (1..20 of [A-Za-z0-9_]) for this watch in the scene");
  }
  return name;
}

std::string igtlErrorDeviceName(const std::string& device_name) { return device_name.substr(0, 15) + "Error"; }

std::string igtlErrorText(const ErrorBound& msg) {
  if (!msg.valid) return "status=" + msg.status + " message=" + msg.message;
  char text[160];
  std::snprintf(text, sizeof text, "status=%s rms_mm=%.3f bound_mm=%.3f worst_mm=%.3f", msg.status.c_str(),
                msg.rms * 1e3, msg.bound * 1e3, msg.worst_case * 1e3);
  return text;
}

std::string igtlErrorTextForWire(const ErrorBound& msg, bool& truncated) {
  bool replaced = false;  // an ErrorBound's message may carry any bytes: keep the STRING valid UTF-8
  return truncateIgtlText(sanitizeIgtlText(igtlErrorText(msg), replaced), kIgtlMaxStringBytes, "... [truncated]",
                          truncated);
}

IgtlStamp toIgtlStamp(const ros::Time& t) {
  IgtlStamp s;
  s.sec = t.sec;
  s.nsec = t.nsec;
  return s;
}

IgtlBridge::IgtlBridge(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {}

IgtlBridge::~IgtlBridge() { server_.reset(); }

void IgtlBridge::initialize() {
  std::string scene_path;
  if (!pnh_.getParam("scene", scene_path) || scene_path.empty()) {
    throw ConfigError("parameter '" + pnh_.resolveName("scene") + "' (path of the scene YAML) is not set");
  }
  scene_ = loadSceneConfigFile(scene_path);
  std::string node = "surgnav";
  pnh_.param("navigation_node", node, node);
  int port = 18944;
  pnh_.param("igtl_port", port, port);
  if (port < 0 || port > 65535) {
    throw ConfigError("parameter '" + pnh_.resolveName("igtl_port") + "' must be in 0..65535, got " + std::to_string(port));
  }
  pnh_.param("rate", rate_, rate_);
  if (!std::isfinite(rate_) || !(rate_ > 0.0)) {
    throw ConfigError("parameter '" + pnh_.resolveName("rate") + "' must be > 0 Hz, got " + std::to_string(rate_));
  }
  pnh_.param("points_frame", points_frame_, points_frame_);

  // Device names: checked before anything is served, so a bad scene stops the bridge at start.
  std::map<std::string, std::string> owner;  // device name -> watch
  for (const WatchConfig& w : scene_.watches) {
    WatchState state;
    state.device = igtlWatchDeviceName(w);
    state.error_device = igtlErrorDeviceName(state.device);
    for (const std::string& d : {state.device, state.error_device}) {
      if (owner.count(d)) {
        throw ConfigError("watch '" + w.name + "': OpenIGTLink device name '" + d + "' is already used by watch '" +
                          owner[d] + "': give one of them another igtl_name");
      }
      owner[d] = w.name;
    }
    ROS_INFO_STREAM("surgnav_igtl_bridge: watch '" << w.name << "' (" << w.source << " in " << w.target
                                                   << ") -> TRANSFORM '" << state.device << "', STRING '"
                                                   << state.error_device << "'");
    watches_[w.name] = state;
  }

  IgtlServer::Options options;
  options.port = port;
  readExposure(options);
  options.on_points = [this](const IgtlPointList& list) { onPoints(list); };
  options.log = [](IgtlServer::LogLevel level, const std::string& text) {
    if (level == IgtlServer::LogLevel::Info) {
      ROS_INFO_STREAM("surgnav_igtl_bridge: " << text);
    } else if (level == IgtlServer::LogLevel::Warn) {
      ROS_WARN_STREAM("surgnav_igtl_bridge: " << text);
    } else {
      ROS_ERROR_STREAM("surgnav_igtl_bridge: " << text);
    }
  };
  points_pub_ = pnh_.advertise<IgtlPoints>("igtl/points", 10);
  startServer(options);
  pnh_.setParam("bound_port", server_->port());
  ROS_INFO_STREAM("surgnav_igtl_bridge: OpenIGTLink server on " << server_->boundAddress() << " port " << server_->port()
                                                                << ", " << watches_.size()
                                                                     << " watches of '" << scene_path << "' at <= "
                                                                     << rate_ << " Hz each, from /" << node
                                                                     << "/error_bounds");
  error_bounds_sub_ = nh_.subscribe("/" + node + "/error_bounds", 100, &IgtlBridge::onErrorBound, this,
                                    ros::TransportHints().tcpNoDelay());
  tf_static_sub_ = nh_.subscribe("/tf_static", 10, &IgtlBridge::onTfStatic, this);
  image_geometry_sub_ = nh_.subscribe("/" + node + "/image_geometry", 10, &IgtlBridge::onImageGeometry, this);
}

void IgtlBridge::readExposure(IgtlServer::Options& options) {
  pnh_.param("igtl_bind", options.bind_address, options.bind_address);
  // A bad address is a configuration error now, not a port "in use" retried for bind_timeout.
  try {
    const std::vector<std::string> bind = parseIgtlAddressList(options.bind_address);
    if (bind.size() != 1) throw std::invalid_argument("'" + options.bind_address + "' is not one address");
  } catch (const std::invalid_argument& e) {
    throw ConfigError("parameter '" + pnh_.resolveName("igtl_bind") + "': " + e.what() +
                      " (expected a numeric address: 127.0.0.1, 0.0.0.0 or one interface's)");
  }
  std::string allow;
  pnh_.param("igtl_allow", allow, allow);
  try {
    options.allow = parseIgtlAddressList(allow);
  } catch (const std::invalid_argument& e) {
    throw ConfigError("parameter '" + pnh_.resolveName("igtl_allow") + "': " + e.what() +
                      " (expected comma-separated numeric addresses)");
  }
  int max_clients = static_cast<int>(options.max_clients);
  pnh_.param("igtl_max_clients", max_clients, max_clients);
  if (max_clients < 1 || max_clients > 1000) {
    throw ConfigError("parameter '" + pnh_.resolveName("igtl_max_clients") + "' must be in 1..1000, got " +
                      std::to_string(max_clients));
  }
  options.max_clients = static_cast<std::size_t>(max_clients);
  const bool everywhere = options.bind_address == "0.0.0.0" || options.bind_address == "::";
  if (everywhere && options.allow.empty()) {
    ROS_WARN_STREAM("surgnav_igtl_bridge: serving every network interface (igtl_bind " << options.bind_address
                    << ") to any client: every host that reaches this computer receives the poses and can send "
                       "POINT lists; set igtl_allow to the Slicer computers' addresses");
  }
  ROS_INFO_STREAM("surgnav_igtl_bridge: OpenIGTLink exposure: bind " << options.bind_address << ", allow "
                  << (allow.empty() ? std::string("any client") : allow) << ", at most " << options.max_clients
                  << " clients");
}

void IgtlBridge::startServer(const IgtlServer::Options& options) {
  // The port may still be taken by a previous instance that is closing (the server sets SO_REUSEADDR, so
  // TIME_WAIT connections do not hold it). Wait for it rather than give up at once.
  double bind_timeout = 90.0;
  pnh_.param("bind_timeout", bind_timeout, bind_timeout);
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(std::max(bind_timeout, 0.0));
  while (true) {
    try {
      server_ = std::make_unique<IgtlServer>(options);
      return;
    } catch (const IgtlServerError& e) {
      if (!ros::ok() || ros::WallTime::now() >= end) throw;
      ROS_WARN_STREAM_THROTTLE(10.0, "surgnav_igtl_bridge: " << e.what() << "; retrying for up to " << bind_timeout
                                                             << " s (~bind_timeout)");
      ros::WallDuration(1.0).sleep();
    }
  }
}

void IgtlBridge::onErrorBound(const ErrorBound::ConstPtr& msg) {
  try {
    handleErrorBound(*msg);
  } catch (const std::exception& e) {
    ROS_ERROR_STREAM_THROTTLE(5.0, "surgnav_igtl_bridge: ErrorBound of watch '" << msg->name << "' not sent: " << e.what());
  }
}

void IgtlBridge::handleErrorBound(const ErrorBound& bound) {
  const ErrorBound* msg = &bound;
  const auto it = watches_.find(msg->name);
  if (it == watches_.end()) {
    if (warned_.insert("watch " + msg->name).second) {
      ROS_WARN_STREAM("surgnav_igtl_bridge: ErrorBound of watch '" << msg->name
                                                                  << "', which the bridge's scene does not have: ignored");
    }
    return;
  }
  WatchState& s = it->second;
  const bool valid = msg->valid && allFinite(msg->transform);
  const auto period =
      std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(1.0 / rate_));
  if (!s.gate.admit(valid, msg->status, ros_conv::toStamp(msg->header.stamp), std::chrono::steady_clock::now(), period)) {
    return;
  }
  const IgtlStamp stamp = toIgtlStamp(msg->header.stamp.isZero() ? ros::Time::now() : msg->header.stamp);
  if (valid) server_->sendTransform(s.device, toRigid(msg->transform), stamp);
  bool truncated = false;
  const std::string text = igtlErrorTextForWire(*msg, truncated);
  if (truncated && warned_.insert("long text " + msg->name).second) {
    ROS_WARN_STREAM("surgnav_igtl_bridge: the status text of watch '" << msg->name << "' has more than "
                                                                       << kIgtlMaxStringBytes
                                                                       << " bytes (an OpenIGTLink STRING's limit): cut");
  }
  server_->sendString(s.error_device, text, stamp);
}

void IgtlBridge::onTfStatic(const tf2_msgs::TFMessage::ConstPtr& msg) {
  for (const geometry_msgs::TransformStamped& t : msg->transforms) {
    try {  // one edge that fails does not keep the others from Slicer
      handleStaticEdge(t);
    } catch (const std::exception& e) {
      ROS_ERROR_STREAM_THROTTLE(5.0, "surgnav_igtl_bridge: static edge " << t.header.frame_id << " -> "
                                                                         << t.child_frame_id << " not sent: " << e.what());
    }
  }
}

void IgtlBridge::handleStaticEdge(const geometry_msgs::TransformStamped& t) {
  const std::string parent = stripSlash(t.header.frame_id), child = stripSlash(t.child_frame_id);
  const std::string key = parent + "\n" + child;
  static_edges_[child] = t;
  const auto previous = sent_static_.find(key);
  if (previous != sent_static_.end() && same(previous->second, t.transform)) return;
  std::string problem;
  if (!sendStatic(t, problem)) {
    if (warned_.insert("edge " + key).second) {
      ROS_WARN_STREAM("surgnav_igtl_bridge: static edge " << parent << " -> " << child << " not sent: " << problem);
    }
    return;
  }
  sent_static_[key] = t.transform;
}

void IgtlBridge::onImageGeometry(const ImageGeometries::ConstPtr& msg) {
  for (const ImageGeometry& g : msg->images) {
    try {
      handleImageGeometry(g);
    } catch (const std::exception& e) {
      ROS_ERROR_STREAM_THROTTLE(5.0, "surgnav_igtl_bridge: image geometry of " << g.header.frame_id << ": " << e.what());
    }
  }
}

void IgtlBridge::handleImageGeometry(const ImageGeometry& g) {
  const std::string frame = stripSlash(g.header.frame_id);
  const auto old = images_.find(frame);
  if (old != images_.end() && old->second.pixel_spacing == g.pixel_spacing) return;
  images_[frame] = g;
  // The image edge goes out again with its new scale.
  const auto edge = static_edges_.find(frame);
  std::string problem;
  if (edge != static_edges_.end() && !sendStatic(edge->second, problem)) {
    ROS_WARN_STREAM("surgnav_igtl_bridge: image edge of " << frame << " not sent: " << problem);
  }
}

bool IgtlBridge::sendStatic(const geometry_msgs::TransformStamped& t, std::string& problem) {
  const std::string parent = stripSlash(t.header.frame_id), child = stripSlash(t.child_frame_id);
  const std::string device = igtlCamelCase(child) + "To" + igtlCamelCase(parent);
  if (!isValidIgtlDeviceName(device)) {
    problem = "its OpenIGTLink name '" + device + "' has " + std::to_string(device.size()) + " characters (max 20)";
    return false;
  }
  if (!allFinite(t.transform)) {
    problem = "it is not finite";
    return false;
  }
  for (const auto& w : watches_) {
    if (w.second.device == device || w.second.error_device == device) {
      problem = "watch '" + w.first + "' uses '" + device + "'";
      return false;
    }
  }
  IgtlRigid T = toRigid(t.transform);
  const auto image = images_.find(child);
  if (image != images_.end()) {
    // PLUS's ImageToProbe: pixels to mm, the pixel scale in the 3x3 block (the out-of-plane axis at the mean).
    const double sx = image->second.pixel_spacing[0], sy = image->second.pixel_spacing[1];
    const double scale[3] = {sx * 1e3, sy * 1e3, 0.5 * (sx + sy) * 1e3};  // mm/pixel
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) T.rotation[3 * r + c] *= scale[c];
  }
  server_->sendTransform(device, T, toIgtlStamp(t.header.stamp), true);
  ROS_INFO_STREAM("surgnav_igtl_bridge: static edge " << parent << " -> " << child << " sent as TRANSFORM '" << device
                                                      << "'" << (image != images_.end() ? " with its pixel scale" : "")
                                                      << " (latched for new clients)");
  return true;
}

void IgtlBridge::onPoints(const IgtlPointList& list) {
  try {  // on a server thread: the server would catch it too, but the message names the list here
    publishPoints(list);
  } catch (const std::exception& e) {
    ROS_ERROR_STREAM("surgnav_igtl_bridge: POINT '" << list.device_name << "' from " << list.sender
                                                    << " not published: " << e.what());
  }
}

void IgtlBridge::publishPoints(const IgtlPointList& list) {
  IgtlPoints msg;
  msg.header.stamp = ros::Time::now();
  msg.header.frame_id = points_frame_;
  msg.sent_stamp = ros::Time(list.stamp.sec, list.stamp.nsec);
  msg.device_name = list.device_name;
  msg.sender = list.sender;
  for (const IgtlPoint& p : list.points) {
    geometry_msgs::Point q;
    q.x = p.position[0];
    q.y = p.position[1];
    q.z = p.position[2];
    msg.labels.push_back(p.name);
    msg.groups.push_back(p.group);
    msg.points.push_back(q);
  }
  ROS_INFO_STREAM("surgnav_igtl_bridge: POINT '" << list.device_name << "' from client " << list.client_id << " ("
                                                 << list.sender << " port " << list.sender_port << "): "
                                                 << list.points.size() << " points -> " << pnh_.resolveName("igtl/points")
                                                 << " (frame " << points_frame_ << ")");
  points_pub_.publish(msg);
}

}  // namespace surgnav
