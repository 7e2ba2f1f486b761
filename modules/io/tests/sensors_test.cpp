#include <gtest/gtest.h>

#include "orbis/core/Error.h"
#include "orbis/io/Calibration.h"
#include "orbis/io/Sensors.h"

using namespace orbis;

TEST(Sensors, AutoDetectsUnambiguousRoles) {
  io::SensorParams p;
  const std::vector<io::LabelInfo> labels = {{"CAM", "mrpt::obs::CObservationStereoImages", 10},
                                             {"GPS1", "mrpt::obs::CObservationGPS", 5},
                                             {"GPS2", "mrpt::obs::CObservationGPS", 5},
                                             {"XS", "mrpt::obs::CObservationIMU", 100}};
  const auto r = io::resolveRoles(p, labels);
  EXPECT_EQ(r.labelFor("stereo"), "CAM");
  EXPECT_EQ(r.labelFor("imu"), "XS");
  EXPECT_EQ(r.labelFor("gps"), "");  // two candidates: the user must choose
  p.gps = "GPS2";
  EXPECT_EQ(io::resolveRoles(p, labels).labelFor("gps"), "GPS2");
  p.gps = "GPS3";
  try {
    io::resolveRoles(p, labels);
    FAIL();
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("did you mean"), std::string::npos) << e.what();
  }
  p.gps = "XS";
  EXPECT_THROW(io::resolveRoles(p, labels), core::InputError);  // an IMU is not a GPS
}

TEST(Sensors, PoseOverrideParsesAndValidates) {
  io::SensorParams p;
  p.stereo_pose = "0.1 0 1.5 -90 0 -90";
  EXPECT_TRUE(p.isValid(nullptr));
  const auto pose = p.poseOverride("stereo");
  ASSERT_TRUE(pose);
  EXPECT_NEAR(pose->z(), 1.5, 1e-12);
  EXPECT_NEAR(pose->yaw(), -M_PI / 2, 1e-12);
  EXPECT_FALSE(p.poseOverride("imu"));
  p.imu_pose = "1 2 3";
  std::string err;
  EXPECT_FALSE(p.isValid(&err));
  EXPECT_NE(err.find("imu_pose"), std::string::npos) << err;
}

TEST(Calibration, ImplausibleCalibrationsAreNamedWithTheirValues) {
  mrpt::img::TCamera c;
  c.ncols = 640;
  c.nrows = 480;
  c.fx(500);
  c.fy(500);
  c.cx(320);
  c.cy(240);
  EXPECT_EQ(io::calibrationProblem(c), "");
  auto sized = [&](uint32_t w, uint32_t h) {
    mrpt::img::TCamera b = c;
    b.ncols = w;
    b.nrows = h;
    return io::calibrationProblem(b, "left camera");
  };
  EXPECT_NE(sized(0, 0).find("left camera calibration: image size 0x0 is not a camera's"), std::string::npos) << sized(0, 0);
  EXPECT_NE(sized(100000, 100000).find("100000x100000"), std::string::npos);
  EXPECT_NE(sized(0xFFFFFFFFu, 0xFFFFFFFFu).find("4294967295x4294967295"), std::string::npos) << sized(0xFFFFFFFFu, 0xFFFFFFFFu);
  mrpt::img::TCamera f = c;
  f.fx(std::nan(""));
  EXPECT_NE(io::calibrationProblem(f).find("focal length"), std::string::npos);
  f = c;
  f.cx(5000);
  EXPECT_NE(io::calibrationProblem(f).find("principal point"), std::string::npos);
  f = c;
  f.dist[0] = INFINITY;
  EXPECT_NE(io::calibrationProblem(f).find("distortion"), std::string::npos);
}
