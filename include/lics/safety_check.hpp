// Geometric safety check of LiCS (paper §II-C): Eigen only, no roscpp, so it is unit-tested with gtest.
//
// The C++ twin of src/lics/safety.py (same names, same decisions; both checked against test/safety_vectors.json).
// Points are scan returns already transformed into base_link (x forward, y left), metres. The robot is the
// rectangle length × width centred on base_link, inflated by `margin` on every side. A command (v, ω) held
// constant moves it on a line (ω = 0) or on a circle about the centre of rotation (0, R), R = v / ω:
//  - linear ROI: x·v > 0 and |y| ≤ h/2;
//  - radial ROI: the annulus R_i ≤ ‖p − (0, R)‖ ≤ R_o, R_o = √((|R| + h/2)² + (l/2)²), R_i = max(0, |R| − h/2).
// Inside the ROI the exact time at which the rectangle first touches a point is computed in closed form (the
// point circles the centre in the robot frame; its entry is the first crossing of a rectangle edge). The region
// swept during the horizon Δt is the set of points with time to collision ≤ Δt.
//
// Decision: ttc ≥ Δt → pass; else steer: the nearest ω' = ω ± k·steer_step (k = 1 … steer_range / steer_step,
// + before −) whose arc at the same v is free for Δt; else stop_ttc ≤ ttc < Δt → scale (v, ω) by ttc / Δt;
// blocked → rotate in place with
// the commanded ω if |ω| ≥ rotate_min_w and that rotation is free for Δt; else back up at backup_speed when
// driving forward with the nearest point ahead closer than backup_clearance and backing up is free; else stop.
//
// Scans (scanReturns, checkReturns): a beam is a return (finite, in [range_min, range_max]), no return (+inf or
// beyond range_max: free), or no data (NaN, -inf, zero, negative, below range_min). A beam without data is never
// free: its ray, sampled every kInvalidRayStep from range_min out to what the command can reach within the
// horizon, counts as obstacle points (samples inside the footprint left out), so it blocks only the motions whose
// swept region it crosses. BlindScanMonitor latches "blind" when the valid returns suddenly fall below
// min_valid_fraction of the beams (every beam inf, zero or NaN at once); a blind scan stops every command.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace lics {

/// Points in base_link, one column per point (2 × n), metres.
using Points2 = Eigen::Matrix<double, 2, Eigen::Dynamic>;

/// |ω| below this is linear motion, rad/s (same constant as LINEAR_W_EPS in safety.py).
constexpr double kLinearWEps = 1e-6;
/// Spacing of the obstacle points along the ray of a beam without data, m (INVALID_RAY_STEP in safety.py).
constexpr double kInvalidRayStep = 0.05;

struct SafetyConfig {
  double length = 0.508;            // l: footprint along x, centred on base_link, m
  double width = 0.430;             // h: footprint along y, m
  double margin = 0.03;             // added to every side of the footprint, m
  double horizon = 0.5;             // Δt: a command must be collision-free for this long, s
  double stop_ttc = 0.15;           // below this time to collision the commanded arc is blocked, s
  double rotate_min_w = 0.1;        // recovery rotates in place only if |ω| is at least this, rad/s
  double backup_speed = 0.2;        // recovery backing-up speed, m/s (0 disables backing up)
  double backup_clearance = 0.05;   // back up only when the nearest point ahead is closer than this, m
  double steer_range = 1.0;         // a blocked arc may become a free one this far in ω at the same v (0: off), rad/s
  double steer_step = 0.1;          // ω spacing of the candidate arcs, rad/s
  double max_range = 5.0;           // returns farther than this are ignored, m
  double min_valid_fraction = 0.02; // fewer valid returns than this fraction of the beams, suddenly: blind (0: off)

  double halfLength() const { return 0.5 * length + margin; }
  double halfWidth() const { return 0.5 * width + margin; }

  /// Empty when valid, else a message naming the first inconsistent value (same rules as SafetyConfig.check()).
  std::string check() const {
    const auto positive = [](double x) { return std::isfinite(x) && x > 0.0; };
    const auto non_negative = [](double x) { return std::isfinite(x) && x >= 0.0; };
    if (!positive(length)) return "safety length=" + std::to_string(length) + " must be a positive finite number";
    if (!positive(width)) return "safety width=" + std::to_string(width) + " must be a positive finite number";
    if (!positive(horizon)) return "safety horizon=" + std::to_string(horizon) + " must be a positive finite number";
    if (!positive(max_range))
      return "safety max_range=" + std::to_string(max_range) + " must be a positive finite number";
    if (!non_negative(margin)) return "safety margin=" + std::to_string(margin) + " must be a finite number >= 0";
    if (!non_negative(stop_ttc))
      return "safety stop_ttc=" + std::to_string(stop_ttc) + " must be a finite number >= 0";
    if (!non_negative(rotate_min_w))
      return "safety rotate_min_w=" + std::to_string(rotate_min_w) + " must be a finite number >= 0";
    if (!non_negative(backup_speed))
      return "safety backup_speed=" + std::to_string(backup_speed) + " must be a finite number >= 0";
    if (!non_negative(backup_clearance))
      return "safety backup_clearance=" + std::to_string(backup_clearance) + " must be a finite number >= 0";
    if (!non_negative(steer_range))
      return "safety steer_range=" + std::to_string(steer_range) + " must be a finite number >= 0";
    if (!non_negative(steer_step))
      return "safety steer_step=" + std::to_string(steer_step) + " must be a finite number >= 0";
    if (!(std::isfinite(min_valid_fraction) && min_valid_fraction >= 0.0 && min_valid_fraction <= 1.0))
      return "safety min_valid_fraction=" + std::to_string(min_valid_fraction) + " must be in [0, 1]";
    if (steer_range > 0.0 && steer_step <= 0.0)
      return "safety steer_step=" + std::to_string(steer_step) + " must be > 0 when steer_range > 0";
    if (stop_ttc > horizon)
      return "safety stop_ttc=" + std::to_string(stop_ttc) + " s must not exceed horizon=" + std::to_string(horizon) +
             " s";
    if (max_range <= std::hypot(halfLength(), halfWidth()))
      return "safety max_range=" + std::to_string(max_range) + " m must exceed the footprint's half-diagonal";
    return "";
  }
};

enum class Verdict { kPass = 0, kScaled = 1, kRotate = 2, kBackUp = 3, kStop = 4, kSteer = 5 };

/// Lower-case name as in the test vectors: pass, scaled, rotate, back_up, stop, steer.
inline const char* verdictName(Verdict v) {
  switch (v) {
    case Verdict::kPass: return "pass";
    case Verdict::kScaled: return "scaled";
    case Verdict::kRotate: return "rotate";
    case Verdict::kBackUp: return "back_up";
    case Verdict::kStop: return "stop";
    case Verdict::kSteer: return "steer";
  }
  return "?";
}

struct SafetyDecision {
  double v = 0.0;                                        // safe forward speed, m/s
  double w = 0.0;                                        // safe turn rate, rad/s
  Verdict verdict = Verdict::kStop;                      // what was done to the command
  double ttc = std::numeric_limits<double>::infinity();  // time to collision of the requested command, s
};

namespace detail {

constexpr double kTwoPi = 6.283185307179586476925286766559;

/// Angle in (0, 2π] a point at theta0 turns about the centre, in the sense −w, to reach theta.
inline double travel(double theta0, double theta, double w) {
  double delta = w > 0.0 ? theta0 - theta : theta - theta0;
  delta = std::fmod(delta, kTwoPi);
  if (delta < 0.0) delta += kTwoPi;
  return delta <= 0.0 ? kTwoPi : delta;
}

}  // namespace detail

/// The paper's region of interest: true if the command could ever hit point p (see the file comment).
inline bool inRoi(const Eigen::Vector2d& p, double v, double w, const SafetyConfig& cfg) {
  const double a = cfg.halfLength(), b = cfg.halfWidth();
  if (std::abs(w) < kLinearWEps) {
    if (v == 0.0) return false;
    return p.x() * v > 0.0 && std::abs(p.y()) <= b;
  }
  const double rc = v / w;
  const double rho = std::hypot(p.x(), p.y() - rc);
  const double r_i = std::max(0.0, std::abs(rc) - b);
  const double r_o = std::hypot(std::abs(rc) + b, a);
  return rho >= r_i && rho <= r_o;
}

/// Time until the inflated footprint moving with constant (v, w) first touches p, s (+inf if never). A point
/// already inside counts as hit now when the motion pushes the nearest edge toward it, else it is ignored.
inline double collisionTime(const Eigen::Vector2d& p, double v, double w, const SafetyConfig& cfg) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (v == 0.0 && w == 0.0) return kInf;
  const double a = cfg.halfLength(), b = cfg.halfWidth();
  const double x = p.x(), y = p.y();
  const auto sign = [](double s) { return static_cast<double>((s > 0.0) - (s < 0.0)); };
  if (std::abs(x) <= a && std::abs(y) <= b) {
    const bool front_back = (a - std::abs(x)) <= (b - std::abs(y));
    const double approach = front_back ? (v - w * y) * sign(x) : (w * x) * sign(y);
    return approach > 0.0 ? 0.0 : kInf;
  }
  if (std::abs(w) < kLinearWEps) {
    const double along = sign(v) * x;
    if (std::abs(y) <= b && along > a) return (along - a) / std::abs(v);
    return kInf;
  }
  if (!inRoi(p, v, w, cfg)) return kInf;
  const double rc = v / w;
  const double px = x, py = y - rc;  // relative to the centre of rotation
  const double rho2 = px * px + py * py;
  const double theta0 = std::atan2(py, px);
  double best = kInf;
  for (const double edge_x : {a, -a}) {  // front and back edges: x = ±a, |y| ≤ b
    const double disc = rho2 - edge_x * edge_x;
    if (disc < 0.0) continue;
    const double root = std::sqrt(disc);
    for (const double s : {1.0, -1.0}) {
      const double ey = s * root;
      if (std::abs(ey + rc) <= b) best = std::min(best, detail::travel(theta0, std::atan2(ey, edge_x), w));
    }
  }
  for (const double edge_y : {b, -b}) {  // left and right sides: y = ±b, |x| ≤ a
    const double dy = edge_y - rc;
    const double disc = rho2 - dy * dy;
    if (disc < 0.0) continue;
    const double root = std::sqrt(disc);
    for (const double s : {1.0, -1.0}) {
      const double ex = s * root;
      if (std::abs(ex) <= a) best = std::min(best, detail::travel(theta0, std::atan2(dy, ex), w));
    }
  }
  return best / std::abs(w);
}

/// The smallest collisionTime over all points (columns of `points`), s.
inline double timeToCollision(const Points2& points, double v, double w, const SafetyConfig& cfg) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < points.cols(); ++i) best = std::min(best, collisionTime(points.col(i), v, w, cfg));
  return best;
}

/// Distance the robot can drive straight along sign(v) before touching a point, m (+inf if none).
inline double linearFreeDistance(const Points2& points, double v, const SafetyConfig& cfg) {
  return timeToCollision(points, v >= 0.0 ? 1.0 : -1.0, 0.0, cfg);
}

/// Drops non-finite points and points farther than cfg.max_range (what check() looks at).
inline Points2 pointsInRange(const Points2& points, const SafetyConfig& cfg) {
  Points2 out(2, points.cols());
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const auto p = points.col(i);
    if (p.allFinite() && std::hypot(p.x(), p.y()) <= cfg.max_range) out.col(n++) = p;
  }
  out.conservativeResize(2, n);
  return out;
}

/// The turn rate nearest w (at most steer_range away, on the steer_step grid, + before −) whose arc at speed v
/// is free for the horizon; false when there is none, when steering is off, or for v == 0.
inline bool steer(const Points2& pts, double v, double w, const SafetyConfig& cfg, double* out) {
  if (v == 0.0 || cfg.steer_range <= 0.0 || cfg.steer_step <= 0.0) return false;
  const int n = static_cast<int>(std::floor(cfg.steer_range / cfg.steer_step + 1e-9));
  for (int k = 1; k <= n; ++k) {
    for (const double cand : {w + k * cfg.steer_step, w - k * cfg.steer_step}) {
      if (timeToCollision(pts, v, cand, cfg) >= cfg.horizon) {
        *out = cand;
        return true;
      }
    }
  }
  return false;
}

/// Vets the command (v, w) against points in base_link (already filtered by pointsInRange).
inline SafetyDecision decideFiltered(const Points2& pts, double v, double w, const SafetyConfig& cfg) {
  SafetyDecision d;
  if (!std::isfinite(v) || !std::isfinite(w)) {
    d.ttc = 0.0;
    return d;  // stop
  }
  if (v == 0.0 && w == 0.0) {
    d.verdict = Verdict::kPass;
    return d;
  }
  d.ttc = timeToCollision(pts, v, w, cfg);
  if (d.ttc >= cfg.horizon) {
    d.v = v, d.w = w, d.verdict = Verdict::kPass;
  } else if (steer(pts, v, w, cfg, &d.w)) {
    d.v = v, d.verdict = Verdict::kSteer;
  } else if (d.ttc >= cfg.stop_ttc) {
    const double k = d.ttc / cfg.horizon;
    d.v = k * v, d.w = k * w, d.verdict = Verdict::kScaled;
  } else if (v != 0.0 && std::abs(w) >= cfg.rotate_min_w && timeToCollision(pts, 0.0, w, cfg) >= cfg.horizon) {
    d.v = 0.0, d.w = w, d.verdict = Verdict::kRotate;
  } else if (v > 0.0 && cfg.backup_speed > 0.0 && timeToCollision(pts, 1.0, 0.0, cfg) < cfg.backup_clearance &&
             timeToCollision(pts, -cfg.backup_speed, 0.0, cfg) >= cfg.horizon) {
    d.v = -cfg.backup_speed, d.w = 0.0, d.verdict = Verdict::kBackUp;
  } else {
    d.v = 0.0, d.w = 0.0, d.verdict = Verdict::kStop;
  }
  return d;
}

/// Vets the command (v, w) against scan points in base_link (non-finite and far points are ignored).
inline SafetyDecision check(const Points2& points, double v, double w, const SafetyConfig& cfg) {
  return decideFiltered(pointsInRange(points, cfg), v, w, cfg);
}

/// What one scan tells the check, in base_link (the twin of lics.safety.ScanReturns).
struct ScanReturns {
  Points2 points;                            // valid returns within max_range, m
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();  // the laser's position, m
  Points2 invalid_dirs;                      // unit directions of the beams without data
  double invalid_start = 0.0;                // where their rays start (range_min), m
  int beams = 0;                             // the scan's beam count
  int valid = 0;                             // beams that returned (at any distance up to range_max)
  int invalid() const { return static_cast<int>(invalid_dirs.cols()); }
};

/// Splits a scan (beam i at angle_min + i * angle_increment in the laser frame, any sign of the increment) whose
/// laser sits at (mount_x, mount_y, mount_yaw) in base_link into returns and beams without data.
template <typename Ranges>
ScanReturns scanReturns(const Ranges& ranges, double angle_min, double angle_increment, double range_min,
                        double range_max, double mount_x, double mount_y, double mount_yaw, const SafetyConfig& cfg) {
  const Eigen::Index n = static_cast<Eigen::Index>(ranges.size());
  ScanReturns out;
  out.beams = static_cast<int>(n);
  out.origin = Eigen::Vector2d(mount_x, mount_y);
  out.invalid_start = std::max(0.0, range_min);
  out.points.resize(2, n);
  out.invalid_dirs.resize(2, n);
  Eigen::Index np = 0, ni = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double r = static_cast<double>(ranges[static_cast<size_t>(i)]);
    const bool no_return = r == std::numeric_limits<double>::infinity() || (std::isfinite(r) && r > range_max);
    const bool valid = std::isfinite(r) && r >= range_min && r <= range_max && r > 0.0;
    if (no_return) continue;
    const double a = angle_min + angle_increment * static_cast<double>(i) + mount_yaw;
    const double c = std::cos(a), s = std::sin(a);
    if (valid) {
      ++out.valid;
      if (r <= cfg.max_range) out.points.col(np++) = Eigen::Vector2d(mount_x + r * c, mount_y + r * s);
    } else {
      out.invalid_dirs.col(ni++) = Eigen::Vector2d(c, s);
    }
  }
  out.points.conservativeResize(2, np);
  out.invalid_dirs.conservativeResize(2, ni);
  return out;
}

/// How far from base_link anything can matter to a command at speed v (steered and recovery variants included).
inline double reach(double v, const SafetyConfig& cfg) {
  return std::max(std::abs(v), cfg.backup_speed) * cfg.horizon + std::hypot(cfg.halfLength(), cfg.halfWidth());
}

/// Obstacle points along the rays of the beams without data, out to `reach_m` from base_link (samples every
/// kInvalidRayStep from invalid_start; those inside the inflated footprint are left out).
inline Points2 invalidRayPoints(const ScanReturns& ret, double reach_m, const SafetyConfig& cfg) {
  if (ret.invalid() == 0) return Points2(2, 0);
  const double limit = std::min(reach_m, cfg.max_range);
  const double far = limit + ret.origin.norm();
  const int k = std::max(1, static_cast<int>(std::floor((far - ret.invalid_start) / kInvalidRayStep + 1e-9)) + 1);
  Points2 out(2, static_cast<Eigen::Index>(k) * ret.invalid_dirs.cols());
  Eigen::Index m = 0;
  const double a = cfg.halfLength(), b = cfg.halfWidth();
  for (int j = 0; j < k; ++j) {
    const double d = ret.invalid_start + kInvalidRayStep * static_cast<double>(j);
    for (Eigen::Index i = 0; i < ret.invalid_dirs.cols(); ++i) {
      const double px = ret.origin.x() + d * ret.invalid_dirs(0, i);
      const double py = ret.origin.y() + d * ret.invalid_dirs(1, i);
      if (std::hypot(px, py) <= limit && (std::abs(px) > a || std::abs(py) > b)) out.col(m++) = Eigen::Vector2d(px, py);
    }
  }
  out.conservativeResize(2, m);
  return out;
}

/// Tells a blind sensor from open space (the twin of lics.safety.BlindScanMonitor): a scan with fewer valid
/// returns than min_valid_fraction of its beams is blind when it is the first one seen or its count fell below
/// kDropRatio x the previous scan's minus kDropSlack; blind stays until a scan has enough returns again.
class BlindScanMonitor {
 public:
  static constexpr double kDropRatio = 0.25;
  static constexpr int kDropSlack = 5;  // beams

  explicit BlindScanMonitor(double min_valid_fraction = 0.02, int previous = -1, bool blind = false)
      : min_valid_fraction_(min_valid_fraction), previous_(previous), blind_(blind) {}

  /// Takes one scan's counts; returns whether the sensor is judged blind now.
  bool update(int valid, int beams) {
    const bool few = beams > 0 && valid < min_valid_fraction_ * beams;
    if (!few) {
      blind_ = false;
    } else if (previous_ < 0 || valid < kDropRatio * previous_ - kDropSlack) {
      blind_ = true;
    }
    previous_ = valid;
    return blind_;
  }
  bool blind() const { return blind_; }

 private:
  double min_valid_fraction_;
  int previous_;
  bool blind_;
};

/// Vets (v, w) against a scan split by scanReturns: blind stops; beams without data are obstacles along their rays.
inline SafetyDecision checkReturns(const ScanReturns& ret, double v, double w, bool blind, const SafetyConfig& cfg) {
  if (blind) {
    SafetyDecision d;
    d.ttc = 0.0;
    return d;  // stop
  }
  if (!std::isfinite(v) || !std::isfinite(w) || ret.invalid() == 0) return check(ret.points, v, w, cfg);
  const Points2 extra = invalidRayPoints(ret, reach(v, cfg), cfg);
  Points2 all(2, ret.points.cols() + extra.cols());
  all.leftCols(ret.points.cols()) = ret.points;
  all.rightCols(extra.cols()) = extra;
  return check(all, v, w, cfg);
}

}  // namespace lics
