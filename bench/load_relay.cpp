// The latency peer of the node-level load benchmark (scripts/run_load_bench.sh): a trivial roscpp relay that
// subscribes the ten /load/<frame>/pose topics and republishes every PoseStamped unchanged on
// /load_relay/<frame>/pose, from one callback thread (as surgnav_node's tracker thread), TCP_NODELAY like the node.
#include <vector>

#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>

#include "load_common.h"

using namespace surgnav::load;

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]).rfind("--benchmark", 0) == 0) return 0;  // not a Google benchmark
  ros::init(argc, argv, "load_relay");
  ros::NodeHandle nh;
  std::vector<ros::Publisher> pubs;
  std::vector<ros::Subscriber> subs;
  for (int i = 0; i < kBodies; ++i) pubs.push_back(nh.advertise<geometry_msgs::PoseStamped>(relayTopic(i), 1000));
  for (int i = 0; i < kBodies; ++i) {
    ros::Publisher* pub = &pubs[i];
    subs.push_back(nh.subscribe<geometry_msgs::PoseStamped>(
        bodyTopic(i), 100, [pub](const geometry_msgs::PoseStamped::ConstPtr& m) { pub->publish(m); },
        ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay()));
  }
  ros::spin();
  return 0;
}
