#include <gtest/gtest.h>

#include <fstream>

#include "TestUtil.h"
#include "orbis/core/Error.h"
#include "orbis/io/Trajectory.h"

using namespace orbis;

namespace {
io::Trajectory sample() {
  io::Trajectory t;
  for (int i = 0; i < 5; ++i) {
    io::StampedPose p;
    p.time_s = 1403715273.25 + 0.05 * i;
    p.pose.linear() = Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    p.pose.translation() = Eigen::Vector3d(1.5 * i, -0.25 * i, 0.125);
    t.push_back(p);
  }
  return t;
}
void expectSame(const io::Trajectory& a, const io::Trajectory& b, double time_tol, double tol) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(a[i].time_s, b[i].time_s, time_tol);
    EXPECT_LT((a[i].pose.matrix() - b[i].pose.matrix()).norm(), tol);
  }
}
}  // namespace

TEST(Trajectory, TumRoundTrip) {
  test::TempDir d("traj_tum");
  io::writeTum(d / "t.tum", sample());
  EXPECT_EQ(io::detectTrajectoryFormat(d / "t.tum"), io::TrajectoryFormat::Tum);
  expectSame(sample(), io::readTrajectory(d / "t.tum"), 1e-9, 1e-7);
}

TEST(Trajectory, KittiRoundTripWithTimes) {
  test::TempDir d("traj_kitti");
  io::writeKitti(d / "poses.txt", sample());
  std::ofstream times(d / "times.txt");
  for (const auto& p : sample()) times << std::to_string(p.time_s) << "\n";
  times.close();
  EXPECT_EQ(io::detectTrajectoryFormat(d / "poses.txt"), io::TrajectoryFormat::Kitti);
  expectSame(sample(), io::readKitti(d / "poses.txt", d / "times.txt"), 1e-6, 1e-7);
  EXPECT_DOUBLE_EQ(io::readKitti(d / "poses.txt")[3].time_s, 3.0);
}

TEST(Trajectory, EurocRoundTrip) {
  test::TempDir d("traj_euroc");
  io::writeEurocGroundTruth(d / "data.csv", sample());
  EXPECT_EQ(io::detectTrajectoryFormat(d / "data.csv"), io::TrajectoryFormat::Euroc);
  expectSame(sample(), io::readTrajectory(d / "data.csv"), 1e-6, 1e-7);
}

TEST(Trajectory, BadRowsNameTheLine) {
  test::TempDir d("traj_bad");
  std::ofstream(d / "a.tum") << "# header\n0 0 0 0 0 0 0 1\n1 0 0 x 0 0 0 1\n";
  try {
    io::readTum(d / "a.tum");
    FAIL();
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("a.tum:3"), std::string::npos) << e.what();
  }
  std::ofstream(d / "b.tum") << "0 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n";
  EXPECT_THROW(io::readTum(d / "b.tum"), core::InputError);  // time does not increase
  std::ofstream(d / "c.tum") << "0 0 0 0 0 0 0 0\n";
  EXPECT_THROW(io::readTum(d / "c.tum"), core::InputError);  // zero quaternion
  std::ofstream(d / "d.txt") << "1 2 3\n";
  EXPECT_THROW(io::readTrajectory(d / "d.txt"), core::InputError);
  EXPECT_THROW(io::readTum(d / "missing.tum"), core::InputError);
}
