// tools/safety_bench.cpp — the cost of one lics::check() with and without steering, in the worst case for
// steering: a wall 0.45 m ahead across the whole width plus 500 random points (700 in all), so no candidate arc
// is free and all 20 are tried. Not built by catkin; from the repository root:
//   g++ -O2 -std=c++17 -Iinclude -I/usr/include/eigen3 tools/safety_bench.cpp -o build/safety_bench && build/safety_bench
#include "lics/safety_check.hpp"
#include <chrono>
#include <cstdio>
#include <random>
int main() {
  lics::SafetyConfig cfg;
  std::mt19937 g(0); std::uniform_real_distribution<double> u(-3, 3);
  lics::Points2 pts(2, 700);
  for (int i = 0; i < 200; ++i) { pts(0, i) = 0.45; pts(1, i) = -1.5 + 3.0 * i / 199; }
  for (int i = 200; i < 700; ++i) { pts(0, i) = u(g); pts(1, i) = u(g); }
  for (double range : {1.0, 0.0}) {
    cfg.steer_range = range;
    auto d = lics::check(pts, 1.0, 0.0, cfg);
    auto t0 = std::chrono::steady_clock::now();
    const int n = 2000;
    for (int k = 0; k < n; ++k) d = lics::check(pts, 1.0, 0.0, cfg);
    double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() / n;
    std::printf("steer_range %.1f verdict %s: %.1f us\n", range, lics::verdictName(d.verdict), us);
  }
}
