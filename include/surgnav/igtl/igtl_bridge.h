// surgnav_igtl_bridge: the navigation scene to 3D Slicer over OpenIGTLink (doc/slicer.md).
//
// Subscribes /<navigation_node>/error_bounds (surgnav/ErrorBound) and /tf_static; serves IgtlServer clients:
// - each VALID watch as a TRANSFORM named by its device name (the scene's igtl_name, default CamelCase
//   <Source>To<Target>): T_target_source with the translation in millimetres, header timestamp = the pose's
//   stamp; plus a STRING "<first 15 characters of the device name>Error" with
//   "status=OK rms_mm=... bound_mm=... worst_mm=..." (the ErrorBound's rms, bound and worst_case in mm);
// - an INVALID watch: no TRANSFORM (Slicer would keep showing the last pose as if current), only the STRING
//   "status=<STATUS> message=<the ErrorBound's message>";
//   both at most `rate` Hz per watch, a change of validity or status always at once;
// - every static edge of /tf_static, on change and to every client that connects later (latched), as the
//   TRANSFORM <Child>To<Parent> (T_parent_child, mm), e.g. CtToPatientRef; an ultrasound image frame's edge carries
//   its pixel scale in the matrix, as PLUS's ImageToProbe does (UsImageToUsProbe: pixels (u, v, 0, 1) to the probe
//   in mm; columns R e_x sx, R e_y sy, R e_z (sx + sy) / 2 in mm/pixel), from the node's ~image_geometry;
// - POINT lists from clients on ~igtl/points (surgnav/IgtlPoints, metres, frame ~points_frame, `sender` = the
//   client's address).
// Parameters (private): scene (required, the node's scene file), navigation_node (default "surgnav"),
// igtl_port (default 18944; 0 = any free port, the bound one is set as ~bound_port), igtl_bind (default
// "127.0.0.1": this computer only; "0.0.0.0" serves the network), igtl_allow (comma-separated numeric client
// addresses; empty = any that reaches igtl_bind), igtl_max_clients (default 8), rate (Hz, > 0, default 50),
// points_frame (default "ct"), bind_timeout (s, default 90: how long to retry a port in use).
//
// No exception leaves a callback (ros::spin would end the bridge): each is caught and logged. A status text
// longer than a STRING holds (65 535 bytes) is cut, with a warning.
#pragma once

#include <chrono>
#include <map>
#include <memory>
#include <set>
#include <string>

#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>

#include "surgnav/ErrorBound.h"
#include "surgnav/ImageGeometries.h"
#include "surgnav/core/scene_config.h"
#include "surgnav/core/watch_rules.h"
#include "surgnav/igtl/igtl_server.h"

namespace surgnav {

/// "pointer_tip" -> "PointerTip": each part between '_', '/', '-', '.' capitalised, the separators dropped
/// (a leading '/' of a tf frame id is ignored).
std::string igtlCamelCase(const std::string& frame);
/// The watch's TRANSFORM device name: igtl_name, or CamelCase <Source>To<Target>. Throws ConfigError naming
/// the watch when the default is longer than 20 characters (never truncated).
std::string igtlWatchDeviceName(const WatchConfig& watch);
/// The watch's STRING device name: the first 15 characters of its device name + "Error" (<= 20).
std::string igtlErrorDeviceName(const std::string& device_name);
/// The STRING text of an ErrorBound: "status=OK rms_mm=0.712 bound_mm=1.630 worst_mm=2.954" when valid,
/// "status=STALE message=..." otherwise (message last: it runs to the end of the text).
std::string igtlErrorText(const ErrorBound& msg);
/// A ROS time as the wire's stamp (negative or zero times map to 0).
IgtlStamp toIgtlStamp(const ros::Time& t);

/// The STRING text of an ErrorBound cut to what a STRING holds (65 535 bytes, at a UTF-8 character
/// boundary, ending in "... [truncated]"); `truncated` says whether it was cut.
std::string igtlErrorTextForWire(const ErrorBound& msg, bool& truncated);

class IgtlBridge {
 public:
  IgtlBridge(ros::NodeHandle nh, ros::NodeHandle pnh);
  /// Stops the server (joining its threads) before any member its callbacks use is destroyed.
  ~IgtlBridge();
  IgtlBridge(const IgtlBridge&) = delete;
  IgtlBridge& operator=(const IgtlBridge&) = delete;

  /// Reads the parameters and the scene, checks every device name, starts the server, subscribes and
  /// advertises. Throws ConfigError (naming the parameter or watch) or IgtlServerError (port).
  void initialize();

 private:
  struct WatchState {
    std::string device, error_device;
    RateLimitedGate gate;  // the publishing rule the session's watches share (watch_rules.h)
  };

  void onErrorBound(const ErrorBound::ConstPtr& msg);
  void handleErrorBound(const ErrorBound& msg);
  void onTfStatic(const tf2_msgs::TFMessage::ConstPtr& msg);
  void handleStaticEdge(const geometry_msgs::TransformStamped& t);
  void onImageGeometry(const ImageGeometries::ConstPtr& msg);
  void handleImageGeometry(const ImageGeometry& g);
  /// Sends one static edge (scaled when its child is an image frame); false with `problem` when it cannot.
  bool sendStatic(const geometry_msgs::TransformStamped& t, std::string& problem);
  void onPoints(const IgtlPointList& list);
  void publishPoints(const IgtlPointList& list);
  /// Starts the server, retrying for ~bind_timeout s while the port is taken.
  void startServer(const IgtlServer::Options& options);
  /// igtl_bind, igtl_allow, igtl_max_clients into `options` (ConfigError naming the parameter).
  void readExposure(IgtlServer::Options& options);

  ros::NodeHandle nh_, pnh_;
  SceneConfig scene_;
  double rate_ = 50.0;
  std::string points_frame_ = "ct";
  std::map<std::string, WatchState> watches_;             // by watch name
  std::map<std::string, geometry_msgs::Transform> sent_static_;  // by "parent\nchild"
  std::map<std::string, geometry_msgs::TransformStamped> static_edges_;  // by child: the last of /tf_static
  std::map<std::string, ImageGeometry> images_;                         // by image frame
  std::set<std::string> warned_;                          // one warning per unknown watch / unsendable edge
  ros::Subscriber error_bounds_sub_, tf_static_sub_, image_geometry_sub_;
  ros::Publisher points_pub_;  // used by the server's reader threads (onPoints)
  // Last: destroyed first, so its reader threads are joined while points_pub_ and the rest still exist (the
  // destructor also resets it explicitly).
  std::unique_ptr<IgtlServer> server_;
};

}  // namespace surgnav
