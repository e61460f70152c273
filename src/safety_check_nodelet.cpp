// lics/SafetyCheckNodelet: vets every command on lics/cmd_vel_raw against the latest front/scan and publishes
// the safe command on cmd_vel (geometry in include/lics/safety_check.hpp, the C++ twin of lics.safety).
//
// Scan points are transformed from the laser frame into base_frame with tf2 (the mount is static, so the
// latest transform is used). Any doubt stops the robot: no scan or no command for a timeout (watchdog), a scan
// whose frame has no transform, a blind scan (lics::BlindScanMonitor), invalid parameters. Beams without data
// (NaN, zero, negative, below range_min) count as obstacles along their rays. A scan whose header.stamp is
// older than scan_timeout or more than stamp_tolerance in the future is dropped (so the watchdog stops the robot
// if no good scan follows); a clock that jumps backwards makes every earlier input stale (never a negative age).
// Each decision's verdict (lics::Verdict as a number) is published on ~verdict for monitoring and tests, and
// ~heartbeat (std_msgs/Header) at watchdog_rate tells lics_node the check is alive.
//
// Parameters (private namespace; defaults in lics::SafetyConfig / NodeletParams): length, width, margin,
// horizon, stop_ttc, rotate_min_w, backup_speed, backup_clearance, steer_range, steer_step, max_range,
// min_valid_fraction (see lics.safety.SafetyConfig);
// base_frame, scan_timeout, cmd_timeout, watchdog_rate, stamp_tolerance.
#include <geometry_msgs/Twist.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <sensor_msgs/LaserScan.h>
#include <std_msgs/Header.h>
#include <std_msgs/UInt8.h>
#include <tf2_eigen/tf2_eigen.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <Eigen/Geometry>

#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "lics/safety_check.hpp"

namespace lics {

/// ROS-side parameters of the nodelet (the geometry lives in SafetyConfig).
struct NodeletParams {
  std::string base_frame = "base_link";  // frame of the footprint
  double scan_timeout = 0.2;             // no scan for this long -> zero velocity, s
  double cmd_timeout = 0.15;             // no command for this long -> zero velocity, s (3 periods at 20 Hz)
  double watchdog_rate = 50.0;           // how often the watchdog looks (and republishes zero while stale), Hz
  double stamp_tolerance = 0.2;          // a scan stamped more than this in the future is dropped, s

  std::string check() const {
    if (base_frame.empty()) return "base_frame must not be empty";
    if (!(std::isfinite(scan_timeout) && scan_timeout > 0.0)) return "scan_timeout must be > 0 s";
    if (!(std::isfinite(cmd_timeout) && cmd_timeout > 0.0)) return "cmd_timeout must be > 0 s";
    if (!(std::isfinite(watchdog_rate) && watchdog_rate > 0.0)) return "watchdog_rate must be > 0 Hz";
    if (!(std::isfinite(stamp_tolerance) && stamp_tolerance >= 0.0)) return "stamp_tolerance must be >= 0 s";
    return "";
  }
};

class SafetyCheckNodelet : public nodelet::Nodelet {
 public:
  void onInit() override {
    ros::NodeHandle& nh = getNodeHandle();
    ros::NodeHandle& pnh = getPrivateNodeHandle();
    loadParams(pnh);
    monitor_ = BlindScanMonitor(cfg_.min_valid_fraction);
    tf_buffer_ = std::make_unique<tf2_ros::Buffer>();
    tf_listener_ = std::make_unique<tf2_ros::TransformListener>(*tf_buffer_, nh);
    pub_ = nh.advertise<geometry_msgs::Twist>("cmd_vel", 1);
    verdict_pub_ = pnh.advertise<std_msgs::UInt8>("verdict", 10);
    heartbeat_pub_ = pnh.advertise<std_msgs::Header>("heartbeat", 10);
    scan_sub_ = nh.subscribe("front/scan", 1, &SafetyCheckNodelet::onScan, this, ros::TransportHints().tcpNoDelay());
    cmd_sub_ = nh.subscribe("lics/cmd_vel_raw", 1, &SafetyCheckNodelet::onCmd, this, ros::TransportHints().tcpNoDelay());
    timer_ = nh.createTimer(ros::Duration(1.0 / params_.watchdog_rate), &SafetyCheckNodelet::onTimer, this);
    NODELET_INFO("safety check: footprint %.3f x %.3f m + %.3f m margin, horizon %.2f s, watchdog %.2f / %.2f s%s",
                 cfg_.length, cfg_.width, cfg_.margin, cfg_.horizon, params_.scan_timeout, params_.cmd_timeout,
                 disabled_ ? " -- DISABLED by invalid parameters: always commanding zero velocity" : "");
  }

 private:
  void loadParams(ros::NodeHandle& pnh) {
    pnh.param("length", cfg_.length, cfg_.length);
    pnh.param("width", cfg_.width, cfg_.width);
    pnh.param("margin", cfg_.margin, cfg_.margin);
    pnh.param("horizon", cfg_.horizon, cfg_.horizon);
    pnh.param("stop_ttc", cfg_.stop_ttc, cfg_.stop_ttc);
    pnh.param("rotate_min_w", cfg_.rotate_min_w, cfg_.rotate_min_w);
    pnh.param("backup_speed", cfg_.backup_speed, cfg_.backup_speed);
    pnh.param("backup_clearance", cfg_.backup_clearance, cfg_.backup_clearance);
    pnh.param("steer_range", cfg_.steer_range, cfg_.steer_range);
    pnh.param("steer_step", cfg_.steer_step, cfg_.steer_step);
    pnh.param("max_range", cfg_.max_range, cfg_.max_range);
    pnh.param("min_valid_fraction", cfg_.min_valid_fraction, cfg_.min_valid_fraction);
    pnh.param("base_frame", params_.base_frame, params_.base_frame);
    pnh.param("scan_timeout", params_.scan_timeout, params_.scan_timeout);
    pnh.param("cmd_timeout", params_.cmd_timeout, params_.cmd_timeout);
    pnh.param("watchdog_rate", params_.watchdog_rate, params_.watchdog_rate);
    pnh.param("stamp_tolerance", params_.stamp_tolerance, params_.stamp_tolerance);
    std::string error = cfg_.check();
    if (error.empty()) error = params_.check();
    if (!error.empty()) {
      // A safety layer that cannot be configured must not let commands through: fail closed, loudly.
      NODELET_FATAL("invalid safety-check parameter in %s: %s; commanding zero velocity until restarted",
                    pnh.getNamespace().c_str(), error.c_str());
      disabled_ = true;
      params_ = NodeletParams();
    }
  }

  void onScan(const sensor_msgs::LaserScan::ConstPtr& msg) {
    const ros::Time now = ros::Time::now();
    if (!msg->header.stamp.isZero()) {
      const double age = (now - msg->header.stamp).toSec();
      if (age > params_.scan_timeout || age < -params_.stamp_tolerance) {
        NODELET_WARN_THROTTLE(1.0, "scan stamped %.2f s %s (limits: %.2f s old, %.2f s ahead): dropped; no fresh "
                              "scan -> zero velocity", std::abs(age), age > 0.0 ? "in the past" : "in the future",
                              params_.scan_timeout, params_.stamp_tolerance);
        return;
      }
    }
    Eigen::Isometry3d laser_to_base = Eigen::Isometry3d::Identity();
    std::string tf_error;
    if (msg->header.frame_id != params_.base_frame) {
      try {
        laser_to_base = tf2::transformToEigen(
            tf_buffer_->lookupTransform(params_.base_frame, msg->header.frame_id, ros::Time(0)));
      } catch (const tf2::TransformException& e) {
        tf_error = e.what();
      }
    }
    ScanReturns returns;
    if (tf_error.empty()) {
      const Eigen::Matrix3d rot = laser_to_base.linear();
      const Eigen::Vector3d trans = laser_to_base.translation();
      returns = scanReturns(msg->ranges, msg->angle_min, msg->angle_increment, msg->range_min, msg->range_max,
                            trans.x(), trans.y(), std::atan2(rot(1, 0), rot(0, 0)), cfg_);
    }
    std::lock_guard<std::mutex> lock(mutex_);
    if (tf_error.empty()) {
      blind_ = monitor_.update(returns.valid, returns.beams);
      if (returns.invalid() > 0 && !blind_) {
        NODELET_WARN_THROTTLE(2.0, "%d of %d beams without data (NaN, zero, negative or below range_min %.2f m): "
                              "counted as obstacles along their rays", returns.invalid(), returns.beams,
                              msg->range_min);
      }
    }
    returns_ = std::move(returns);
    tf_error_ = tf_error;
    scan_frame_ = msg->header.frame_id;
    last_scan_ = now;
  }

  void onCmd(const geometry_msgs::Twist::ConstPtr& msg) {
    geometry_msgs::Twist out;  // zero unless proven safe
    Verdict verdict = Verdict::kStop;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      last_cmd_ = ros::Time::now();
      if (disabled_) {
        NODELET_ERROR_THROTTLE(5.0, "safety check disabled by invalid parameters: commanding zero velocity");
      } else if (!fresh(last_scan_, params_.scan_timeout)) {
        NODELET_WARN_THROTTLE(1.0, "no scan on front/scan for more than %.2f s: commanding zero velocity",
                              params_.scan_timeout);
      } else if (!tf_error_.empty()) {
        NODELET_WARN_THROTTLE(1.0, "no transform %s <- %s (%s): commanding zero velocity",
                              params_.base_frame.c_str(), scan_frame_.c_str(), tf_error_.c_str());
      } else if (blind_) {
        NODELET_WARN_THROTTLE(1.0, "implausible scan: %d of %d beams return (%d without data; min_valid_fraction "
                              "%.3f): sensor blind or covered: commanding zero velocity", returns_.valid,
                              returns_.beams, returns_.invalid(), cfg_.min_valid_fraction);
      } else {
        const SafetyDecision d = checkReturns(returns_, msg->linear.x, msg->angular.z, false, cfg_);
        out.linear.x = d.v;
        out.angular.z = d.w;
        verdict = d.verdict;
        if (verdict != Verdict::kPass) {
          NODELET_DEBUG_THROTTLE(0.5, "command (%.2f, %.2f) -> %s (%.2f, %.2f), time to collision %.3f s",
                                 msg->linear.x, msg->angular.z, verdictName(verdict), d.v, d.w, d.ttc);
        }
      }
    }
    pub_.publish(out);
    publishVerdict(verdict);
  }

  void onTimer(const ros::TimerEvent&) {
    bool stale = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const ros::Time now = ros::Time::now();
      const ros::Time latest = std::max(last_cmd_, last_scan_);
      if (!latest.isZero() && now < latest) {
        NODELET_WARN("ROS time moved backwards by %.2f s: earlier scans and commands are stale; zero velocity until "
                     "fresh ones arrive", (latest - now).toSec());
        last_cmd_ = ros::Time();
        last_scan_ = ros::Time();
      }
      stale = !fresh(last_cmd_, params_.cmd_timeout) || !fresh(last_scan_, params_.scan_timeout);
      if (stale && !last_cmd_.isZero() && !fresh(last_cmd_, params_.cmd_timeout)) {
        NODELET_WARN_THROTTLE(2.0, "watchdog: no command on lics/cmd_vel_raw for more than %.2f s: zero velocity",
                              params_.cmd_timeout);
      }
    }
    if (stale) {
      pub_.publish(geometry_msgs::Twist());
      publishVerdict(Verdict::kStop);
    }
    std_msgs::Header beat;
    beat.stamp = ros::Time::now();
    heartbeat_pub_.publish(beat);
  }

  void publishVerdict(Verdict v) {
    std_msgs::UInt8 m;
    m.data = static_cast<uint8_t>(v);
    verdict_pub_.publish(m);
  }

  // A negative age means the clock jumped backwards (simulated time reset, a bag looped): stale, not fresh.
  bool fresh(const ros::Time& t, double timeout) const {
    if (t.isZero()) return false;
    const double age = (ros::Time::now() - t).toSec();
    return age >= 0.0 && age <= timeout;
  }

  SafetyConfig cfg_;
  NodeletParams params_;
  bool disabled_ = false;
  std::unique_ptr<tf2_ros::Buffer> tf_buffer_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;

  std::mutex mutex_;  // guards everything below
  ScanReturns returns_;
  BlindScanMonitor monitor_{0.02};
  bool blind_ = false;
  std::string tf_error_, scan_frame_;
  ros::Time last_scan_, last_cmd_;

  ros::Publisher pub_, verdict_pub_, heartbeat_pub_;
  ros::Subscriber scan_sub_, cmd_sub_;
  ros::Timer timer_;
};

}  // namespace lics

PLUGINLIB_EXPORT_CLASS(lics::SafetyCheckNodelet, nodelet::Nodelet)
