// The CPU peer of the node-level load benchmark (scripts/run_load_bench.sh): a tf2_ros::TransformListener fed the
// same ten bodies at 1 kHz on /tf (one TFMessage per body, bench/load_generator.cpp ~mode tf) and the static edges
// on /tf_static, doing the five watches' bare lookupTransform(ct, tool<k>_tip, latest) with the rule surgnav_node's
// on_update watches follow: after each message, the watches whose chain holds the updated body (patient_ref: all
// five; tool<k>: watch k; body6..9: none). ~all_watches: the five lookups after every message instead. One
// callback thread: the listener's callback runs first (it subscribed first), then the lookups.
#include <cstdio>
#include <string>

#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include "load_common.h"

using namespace surgnav::load;

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]).rfind("--benchmark", 0) == 0) return 0;  // not a Google benchmark
  ros::init(argc, argv, "load_tf2_peer");
  ros::NodeHandle nh, pnh("~");
  const bool all_watches = pnh.param("all_watches", false);
  tf2_ros::Buffer buffer(ros::Duration(10.0));
  tf2_ros::TransformListener listener(buffer, nh, /*spin_thread=*/false, ros::TransportHints().tcpNoDelay());
  std::string sources[kWatches];
  for (int k = 0; k < kWatches; ++k) sources[k] = watchSource(k);
  unsigned long long lookups = 0, failures = 0, messages = 0;
  double checksum = 0.0;
  auto lookup = [&](int k) {
    ++lookups;
    try {
      const geometry_msgs::TransformStamped T = buffer.lookupTransform(kWatchTarget, sources[k], ros::Time(0));
      checksum += T.transform.translation.x;
    } catch (const tf2::TransformException&) {
      ++failures;
    }
  };
  ros::Subscriber sub = nh.subscribe<tf2_msgs::TFMessage>(
      "/tf", 1000,
      [&](const tf2_msgs::TFMessage::ConstPtr& m) {
        ++messages;
        for (const auto& ts : m->transforms) {
          const std::string& body = ts.child_frame_id;
          for (int k = 0; k < kWatches; ++k) {
            if (all_watches || body == kBodyFrames[0] || body == kBodyFrames[watchBody(k)]) lookup(k);
          }
        }
      },
      ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay());
  ros::spin();
  std::printf("load_tf2_peer: %llu /tf messages, %llu lookups, %llu failed (checksum %g)\n", messages, lookups, failures,
              checksum);
  return 0;
}
