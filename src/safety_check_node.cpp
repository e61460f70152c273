// Standalone safety_check_node: loads lics/SafetyCheckNodelet in-process with nodelet::Loader.
#include <nodelet/loader.h>
#include <ros/ros.h>

#include <map>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  ros::init(argc, argv, "safety_check");
  nodelet::Loader loader(false);
  const ros::M_string remappings = ros::names::getRemappings();
  const std::vector<std::string> my_argv;
  if (!loader.load(ros::this_node::getName(), "lics/SafetyCheckNodelet", remappings, my_argv)) {
    ROS_FATAL("could not load lics/SafetyCheckNodelet (is the package built and sourced?)");
    return 1;
  }
  ros::spin();
  return 0;
}
