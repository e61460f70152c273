// gtest on the Eigen-only safety geometry (no ros::init).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "lics/safety_check.hpp"

TEST(LinearFreeDistance, PointAheadInCorridor) {
  lics::SafetyConfig cfg;
  cfg.margin = 0.0;
  std::vector<Eigen::Vector2d> pts{{1.254, 0.1}, {0.5, 1.0}};
  EXPECT_NEAR(lics::linearFreeDistance(pts, 1.0, cfg), 1.0, 1e-9);
  EXPECT_TRUE(std::isinf(lics::linearFreeDistance(pts, -1.0, cfg)));
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
