// lics/SafetyCheckNodelet: vets /lics/cmd_vel_raw against /front/scan and publishes /cmd_vel.
#include <geometry_msgs/Twist.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <sensor_msgs/LaserScan.h>

#include <cmath>
#include <mutex>
#include <vector>

#include "lics/safety_check.hpp"

namespace lics {

class SafetyCheckNodelet : public nodelet::Nodelet {
 public:
  void onInit() override {
    ros::NodeHandle& nh = getNodeHandle();
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    pnh.param("watchdog_timeout", cfg_.watchdog_timeout, cfg_.watchdog_timeout);
    pnh.param("horizon", cfg_.horizon, cfg_.horizon);
    pnh.param("laser_x", laser_x_, laser_x_);
    pub_ = nh.advertise<geometry_msgs::Twist>("cmd_vel", 1);
    scan_sub_ = nh.subscribe("front/scan", 1, &SafetyCheckNodelet::onScan, this);
    cmd_sub_ = nh.subscribe("lics/cmd_vel_raw", 1, &SafetyCheckNodelet::onCmd, this);
    timer_ = nh.createTimer(ros::Duration(0.02), &SafetyCheckNodelet::onTimer, this);
  }

 private:
  void onScan(const sensor_msgs::LaserScan::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    points_.clear();
    for (size_t i = 0; i < msg->ranges.size(); ++i) {
      const double r = msg->ranges[i];
      if (!std::isfinite(r) || r < msg->range_min || r > msg->range_max) continue;
      const double a = msg->angle_min + msg->angle_increment * static_cast<double>(i);
      points_.emplace_back(laser_x_ + r * std::cos(a), r * std::sin(a));
    }
    last_scan_ = ros::Time::now();
  }

  void onCmd(const geometry_msgs::Twist::ConstPtr& msg) {
    geometry_msgs::Twist out;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      last_cmd_ = ros::Time::now();
      if (fresh(last_scan_)) {
        const double free = linearFreeDistance(points_, msg->linear.x, cfg_);
        if (free > std::abs(msg->linear.x) * cfg_.horizon) out = *msg;
      }
    }
    pub_.publish(out);
  }

  void onTimer(const ros::TimerEvent&) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!last_cmd_.isZero() && !(fresh(last_cmd_) && fresh(last_scan_))) {
      pub_.publish(geometry_msgs::Twist());  // watchdog: stale input -> stop
    }
  }

  bool fresh(const ros::Time& t) const {
    return !t.isZero() && (ros::Time::now() - t).toSec() <= cfg_.watchdog_timeout;
  }

  SafetyConfig cfg_;
  double laser_x_ = 0.055;
  std::mutex mutex_;
  std::vector<Eigen::Vector2d> points_;
  ros::Time last_scan_, last_cmd_;
  ros::Publisher pub_;
  ros::Subscriber scan_sub_, cmd_sub_;
  ros::Timer timer_;
};

}  // namespace lics

PLUGINLIB_EXPORT_CLASS(lics::SafetyCheckNodelet, nodelet::Nodelet)
