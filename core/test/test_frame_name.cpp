// The one frame-name rule (frame_name.h), as the services, the scene and the calibration file apply it.
#include <gtest/gtest.h>

#include "surgnav/core/errors.h"
#include "surgnav/core/frame_name.h"

using namespace surgnav;

TEST(FrameName, AcceptsRosFrameIds) {
  for (const char* ok : {"tracker", "pointer_tip", "ct", "robot/link_1", "us-image.2", "A1"}) {
    EXPECT_TRUE(isValidFrameName(ok)) << ok << ": " << frameNameProblem(ok);
  }
}

TEST(FrameName, RefusesWhatTf2RefusesAndWhatBreaksFiles) {
  EXPECT_NE(frameNameProblem("").find("empty"), std::string::npos);
  EXPECT_NE(frameNameProblem("/lesion").find("use 'lesion'"), std::string::npos) << frameNameProblem("/lesion");
  EXPECT_NE(frameNameProblem("a b").find("white space"), std::string::npos);
  EXPECT_NE(frameNameProblem("tip\t").find("white space"), std::string::npos);
  EXPECT_NE(frameNameProblem("ct:1").find("':'"), std::string::npos);
  EXPECT_NE(frameNameProblem("x\"y").find("'\"'"), std::string::npos);
  EXPECT_FALSE(isValidFrameName(std::string(300, 'a')));
  try {
    checkFrameName("/lesion", "field 'child_frame'");
    FAIL();
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("field 'child_frame': frame name '/lesion'"), std::string::npos) << e.what();
  }
}
