// Geometric safety check of LiCS (paper §II-C): Eigen only, no roscpp, so it is unit-tested with gtest.
//
// Points are scan returns already transformed into base_link (x forward, y left), metres.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <limits>
#include <vector>

namespace lics {

struct SafetyConfig {
  double length = 0.508;   // l: robot length along x, m
  double width = 0.430;    // h: robot width along y, m
  double margin = 0.05;    // added to every side of the rectangle, m
  double horizon = 1.0;    // Δt: look-ahead time of the swept region, s
  double min_horizon_distance = 0.3;  // the swept region is never shorter than this, m
  double watchdog_timeout = 0.2;      // no scan or no command for this long -> zero velocity, s
};

enum class Verdict { kPass = 0, kScaled = 1, kRotate = 2, kBackUp = 3, kStop = 4 };

struct SafeCommand {
  double v = 0.0;
  double w = 0.0;
  Verdict verdict = Verdict::kStop;
};

/// Linear motion (ω = 0): distance the robot can travel along x (sign of v) before its rectangle touches a
/// point, i.e. the nearest point with x·v > 0 beyond the front/back edge and |y| ≤ h/2 (+ margin).
/// Returns +inf when no point is in the corridor.
inline double linearFreeDistance(const std::vector<Eigen::Vector2d>& points, double v, const SafetyConfig& cfg) {
  const double half_l = 0.5 * cfg.length + cfg.margin;
  const double half_h = 0.5 * cfg.width + cfg.margin;
  double best = std::numeric_limits<double>::infinity();
  const double dir = v >= 0.0 ? 1.0 : -1.0;
  for (const auto& p : points) {
    const double along = dir * p.x();
    if (along <= 0.0 || std::abs(p.y()) > half_h) continue;
    const double d = std::max(0.0, along - half_l);
    best = std::min(best, d);
  }
  return best;
}

}  // namespace lics
