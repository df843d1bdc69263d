#include <gtest/gtest.h>

#include "surgnav/core/rotation.h"

using namespace surgnav;

TEST(Rotation, QuarterTurnAboutZ) {
  const Mat3 R = rodrigues(Vec3::UnitZ(), M_PI / 4);
  EXPECT_NEAR(R(0, 0), std::sqrt(0.5), 1e-15);
}
