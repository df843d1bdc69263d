// The peer of bench_lookup_service: a trivial service of the same type (surgnav/LookupPose) that answers
// at once, so the ratio isolates what the node adds to a ROS service round trip. Not a benchmark itself:
// scripts/run_bench.sh starts it beside the node.
#include <ros/ros.h>

#include "surgnav/LookupPose.h"

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]).rfind("--benchmark", 0) == 0) return 0;  // not a benchmark
  ros::init(argc, argv, "surgnav_echo");
  ros::NodeHandle pnh("~");
  const boost::function<bool(surgnav::LookupPose::Request&, surgnav::LookupPose::Response&)> echo =
      [](surgnav::LookupPose::Request& req, surgnav::LookupPose::Response& res) {
        res.success = true;
        res.transform.header.frame_id = req.target_frame;
        res.transform.child_frame_id = req.source_frame;
        return true;
      };
  ros::ServiceServer server = pnh.advertiseService("lookup", echo);
  ros::AsyncSpinner spinner(4);
  spinner.start();
  ros::waitForShutdown();
  return 0;
}
