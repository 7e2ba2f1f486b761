// Metrics against values derived by hand from trajectories with a known, constructed error.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "orbis/core/Error.h"
#include "orbis/eval/Metrics.h"
#include "orbis/eval/Report.h"

using namespace orbis;
using eval::Matches;

namespace {
io::StampedPose makePose(double t, const Eigen::Vector3d& p, double yaw = 0.0) {
  io::StampedPose s;
  s.time_s = t;
  s.pose.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  s.pose.translation() = p;
  return s;
}

/** A wiggly 3-D path so that alignment is well conditioned. */
io::Trajectory wiggle(size_t n) {
  io::Trajectory t;
  for (size_t i = 0; i < n; ++i) {
    const double s = static_cast<double>(i);
    t.push_back(makePose(0.1 * s, {s, 5.0 * std::sin(0.1 * s), 0.5 * std::cos(0.05 * s)}, 0.02 * s));
  }
  return t;
}

Matches identityMatches(size_t n) {
  Matches m;
  for (size_t i = 0; i < n; ++i) m.emplace_back(i, i);
  return m;
}
}  // namespace

TEST(Stats, MatchesNumpyConventions) {
  // values 1..4: mean 2.5, median 2.5, population std sqrt(1.25), rmse sqrt(7.5)
  const auto s = eval::computeStats({4, 1, 3, 2});
  EXPECT_NEAR(s.mean, 2.5, 1e-15);
  EXPECT_NEAR(s.median, 2.5, 1e-15);
  EXPECT_NEAR(s.std, std::sqrt(1.25), 1e-15);
  EXPECT_NEAR(s.rmse, std::sqrt(7.5), 1e-15);
  EXPECT_EQ(s.min, 1);
  EXPECT_EQ(s.max, 4);
  EXPECT_NEAR(s.sse, 30.0, 1e-12);
  EXPECT_NEAR(eval::computeStats({5, 1, 3}).median, 3.0, 1e-15);
}

TEST(Associate, NearestWithinToleranceEachGtOnce) {
  io::Trajectory gt, est;
  for (int i = 0; i < 10; ++i) gt.push_back(makePose(i * 0.1, Eigen::Vector3d::Zero()));
  for (double t : {0.004, 0.101, 0.149, 0.31, 0.5, 0.5001}) est.push_back(makePose(t, Eigen::Vector3d::Zero()));
  const auto m = eval::associate(gt, est, 0.02);
  // 0.004->0, 0.101->1, 0.149 none (0.049 from 0.1, 0.051 from 0.2), 0.31->3, 0.5->5, 0.5001 none (5 used)
  ASSERT_EQ(m.size(), 4u);
  EXPECT_EQ(m[0], (std::pair<size_t, size_t>(0, 0)));
  EXPECT_EQ(m[1], (std::pair<size_t, size_t>(1, 1)));
  EXPECT_EQ(m[2], (std::pair<size_t, size_t>(3, 3)));
  EXPECT_EQ(m[3], (std::pair<size_t, size_t>(5, 4)));
}

TEST(Umeyama, RecoversKnownSimilarity) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 10);
  Eigen::Matrix3Xd src(3, 50), dst(3, 50);
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(4, -2, 9);
  for (int i = 0; i < 50; ++i) {
    src.col(i) = Eigen::Vector3d(n(rng), n(rng), n(rng));
    dst.col(i) = 2.5 * R * src.col(i) + t;
  }
  const auto sim = eval::umeyama(src, dst, true);
  EXPECT_NEAR(sim.scale, 2.5, 1e-12);
  EXPECT_LT((sim.R - R).norm(), 1e-12);
  EXPECT_LT((sim.t - t).norm(), 1e-10);
  const auto rigid = eval::umeyama(src, src, false);
  EXPECT_LT((rigid.R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
}

TEST(Ape, ConstantOffsetWithoutAlignment) {
  const auto gt = wiggle(100);
  io::Trajectory est = gt;
  for (auto& p : est) p.pose.translation() += Eigen::Vector3d(0.3, -0.4, 0.0);  // |e| = 0.5
  const auto r = eval::computeApe(gt, est, identityMatches(gt.size()), "none");
  EXPECT_NEAR(r.translation_m.rmse, 0.5, 1e-12);
  EXPECT_NEAR(r.translation_m.std, 0.0, 1e-12);
  EXPECT_NEAR(r.rotation_deg.max, 0.0, 1e-9);
  // SE(3) alignment removes a rigid offset entirely.
  EXPECT_NEAR(eval::computeApe(gt, est, identityMatches(gt.size()), "se3").translation_m.rmse, 0.0, 1e-9);
}

TEST(Ape, RigidAndScaledCopiesAlignToZero) {
  const auto gt = wiggle(80);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.2, 0.1, 1).normalized()).toRotationMatrix();
  io::Trajectory rigid = gt, scaled = gt;
  for (size_t i = 0; i < gt.size(); ++i) {
    rigid[i].pose.translation() = R * gt[i].pose.translation() + Eigen::Vector3d(10, 20, 30);
    rigid[i].pose.linear() = R * gt[i].pose.linear();
    scaled[i].pose.translation() = 0.25 * (R * gt[i].pose.translation()) + Eigen::Vector3d(1, 2, 3);
    scaled[i].pose.linear() = R * gt[i].pose.linear();
  }
  const auto m = identityMatches(gt.size());
  const auto a = eval::computeApe(gt, rigid, m, "se3");
  EXPECT_LT(a.translation_m.rmse, 1e-9);
  EXPECT_LT(a.rotation_deg.max, 1e-9);
  const auto b = eval::computeApe(gt, scaled, m, "sim3");
  EXPECT_LT(b.translation_m.rmse, 1e-9);
  EXPECT_NEAR(b.alignment.scale, 4.0, 1e-9);
  EXPECT_GT(eval::computeApe(gt, scaled, m, "se3").translation_m.rmse, 1.0);
}

TEST(Ape, AStraightLineTakesTheRotationAboutItFromTheOrientations) {
  // Ground truth along x; the estimate is the same path turned 40 deg about x (what a
  // position-only alignment cannot see) plus a rigid motion.
  io::Trajectory gt, est;
  const Eigen::Matrix3d roll = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (int i = 0; i < 60; ++i) {
    io::StampedPose g = makePose(0.1 * i, {1.0 * i, 0, 0}, 0.3 * std::sin(0.2 * i));
    gt.push_back(g);
    io::StampedPose e = g;
    e.pose.linear() = R * roll * g.pose.linear();
    e.pose.translation() = R * g.pose.translation() + Eigen::Vector3d(3, 4, 5);
    est.push_back(e);
  }
  const auto a = eval::computeApe(gt, est, identityMatches(gt.size()), "se3");
  EXPECT_TRUE(a.degenerate);
  EXPECT_NE(a.warning.find("nearly a straight line"), std::string::npos) << a.warning;
  EXPECT_LT(a.translation_m.rmse, 1e-6);
  EXPECT_LT(a.rotation_deg.max, 1e-6);  // not 40 deg
  // A path that turns is not degenerate, and its rotation needs no help.
  const auto w = eval::computeApe(wiggle(80), wiggle(80), identityMatches(80), "se3");
  EXPECT_FALSE(w.degenerate);
  EXPECT_TRUE(w.warning.empty());
}

TEST(Ape, KnownAlternatingErrors) {
  // Errors +d and -d along z alternate: without alignment every error is d; rmse = mean = d.
  const auto gt = wiggle(60);
  io::Trajectory est = gt;
  const double d = 0.07;
  for (size_t i = 0; i < est.size(); ++i) est[i].pose.translation().z() += (i % 2 ? d : -d);
  const auto r = eval::computeApe(gt, est, identityMatches(gt.size()), "none");
  EXPECT_NEAR(r.translation_m.rmse, d, 1e-12);
  EXPECT_NEAR(r.translation_m.mean, d, 1e-12);
  EXPECT_NEAR(r.translation_m.median, d, 1e-12);
  EXPECT_NEAR(r.translation_m.min, d, 1e-12);
}

TEST(Rpe, ScaleErrorPerFrameAndPerDistance) {
  // gt moves 1 m per frame along x; est 1.1 m per frame: every 1-frame RPE is 0.1 m.
  io::Trajectory gt, est;
  for (int i = 0; i < 50; ++i) {
    gt.push_back(makePose(i, {1.0 * i, 0, 0}));
    est.push_back(makePose(i, {1.1 * i, 0, 0}));
  }
  const auto m = identityMatches(gt.size());
  const auto r = eval::computeRpeFrames(gt, est, m, 1);
  EXPECT_EQ(r.pairs, 49u);
  EXPECT_NEAR(r.translation_m.rmse, 0.1, 1e-12);
  EXPECT_NEAR(r.translation_m.std, 0.0, 1e-12);
  // Per 10 m of ground-truth path: 10 frames apart, error 1.0 m.
  const auto d = eval::computeRpeDistance(gt, est, m, 10.0);
  EXPECT_EQ(d.pairs, 40u);  // i = 0..39, each paired with i + 10
  EXPECT_NEAR(d.translation_m.mean, 1.0, 1e-12);
}

TEST(Rpe, YawRateErrorGivesKnownAngle) {
  io::Trajectory gt, est;
  for (int i = 0; i < 20; ++i) {
    gt.push_back(makePose(i, {1.0 * i, 0, 0}, 0.0));
    est.push_back(makePose(i, {1.0 * i, 0, 0}, 0.01 * i));  // 0.01 rad per frame
  }
  const auto r = eval::computeRpeFrames(gt, est, identityMatches(gt.size()), 1);
  EXPECT_NEAR(r.rotation_deg.mean, 0.01 * 180.0 / M_PI, 1e-9);
}

TEST(Kitti, OnePercentScaleDriftIsOnePercent) {
  io::Trajectory gt, est;
  for (int i = 0; i < 1001; ++i) {
    gt.push_back(makePose(i, {1.0 * i, 0, 0}));
    est.push_back(makePose(i, {1.01 * i, 0, 0}));
  }
  const auto k = eval::computeKitti(gt, est, identityMatches(gt.size()), 10);
  EXPECT_GT(k.segments, 0u);
  // Segment of length L ends at the first frame beyond L metres: L+1 frames -> error 0.01 (L+1).
  // Averaged over segments of 100..800 m this is 1% plus (1/L) per cent: compute exactly.
  double expected = 0;
  size_t n = 0;
  for (int first = 0; first < 1001; first += 10)
    for (double len : {100, 200, 300, 400, 500, 600, 700, 800}) {
      const int last = first + static_cast<int>(len) + 1;
      if (last > 1000) continue;
      expected += 0.01 * (len + 1) / len;
      ++n;
    }
  EXPECT_EQ(k.segments, n);
  EXPECT_NEAR(k.translation_percent, 100.0 * expected / n, 1e-9);
  EXPECT_NEAR(k.rotation_deg_per_100m, 0.0, 1e-9);
}

TEST(Report, EndToEndWithDrift) {
  io::Trajectory gt, est;
  for (int i = 0; i < 200; ++i) {
    gt.push_back(makePose(0.1 * i, {1.0 * i, 0.1 * i, 0}));
    est.push_back(makePose(0.1 * i + 0.001, {1.0 * i, 0.1 * i, 0.0}));
  }
  eval::EvalParams p;
  p.align = "none";
  const auto r = eval::evaluate(gt, est, p);
  EXPECT_EQ(r.ape.matched, 200u);
  EXPECT_NEAR(r.ape.translation_m.rmse, 0.0, 1e-12);
  EXPECT_NEAR(r.path_length_m, 199 * std::sqrt(1.01), 1e-9);
  ASSERT_TRUE(r.kitti.has_value());
  const auto j = eval::toJson(r);
  EXPECT_EQ(j["matched_poses"], 200);
  p.max_time_difference_s = 0.0001;
  EXPECT_THROW(eval::evaluate(gt, est, p), core::InputError);
}

TEST(Report, DriftFromTheStartPoseIsNotHiddenByAlignment) {
  // A straight 100 m path whose estimate heads 1 degree off from the start, in another world
  // frame: from the start pose, the end is 100 sin(1 deg) = 1.745 m off (1.745 %); an SE(3)
  // alignment splits the error over the path and reports less at the end.
  io::Trajectory gt, est;
  const double a = M_PI / 180;
  Eigen::Isometry3d W = Eigen::Isometry3d::Identity();
  W.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  W.translation() = Eigen::Vector3d(10, -4, 2);
  for (int i = 0; i <= 100; ++i) {
    gt.push_back(makePose(i, {1.0 * i, 0, 0}));
    io::StampedPose e = makePose(i, {i * std::cos(a), i * std::sin(a), 0});  // starts right, heads off
    e.pose = W * e.pose;
    est.push_back(e);
  }
  const auto r = eval::evaluate(gt, est, eval::EvalParams{});
  EXPECT_NEAR(r.start_pose_end_error_m, 100 * 2 * std::sin(a / 2), 1e-6);
  EXPECT_NEAR(r.start_pose_drift_percent, 100 * 2 * std::sin(a / 2), 1e-6);
  EXPECT_LT(r.end_point_drift_percent, 0.1 * r.start_pose_drift_percent);
  EXPECT_NEAR(eval::toJson(r)["start_pose_drift_percent"].get<double>(), r.start_pose_drift_percent, 1e-12);
}

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "orbis/eval/PaperMetrics.h"

TEST(FramesCsv, ColumnsAreReadByTheirHeaderAndBadRowsNamed) {
  const auto path = std::filesystem::temp_directory_path() / ("orbis_frames_" + std::to_string(::getpid()) + ".csv");
  {
    std::ofstream out(path);
    out << "frame,time_s,state,map,close_matches\n0,10.0,OK,0,120\n1,10.1,OK,2,95\n";
  }
  const auto close = orbis::eval::readFrameColumn(path.string(), "close_matches");
  ASSERT_EQ(close.size(), 2u);
  EXPECT_EQ(close.at(10000000), 120);
  EXPECT_EQ(close.at(10100000), 95);
  EXPECT_EQ(orbis::eval::readFrameMaps(path.string()).at(10100000), 2);
  EXPECT_THROW(orbis::eval::readFrameColumn(path.string(), "ms_total"), orbis::core::InputError);
  {
    std::ofstream out(path, std::ios::app);
    out << "2,10.2,OK\n";
  }
  try {
    orbis::eval::readFrameColumn(path.string(), "close_matches");
    FAIL() << "a short row was accepted";
  } catch (const orbis::core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find(":4:"), std::string::npos) << e.what();
  }
  std::filesystem::remove(path);
}

TEST(JointApe, OneAlignmentForSeveralTrajectories) {
  // Two agents at the same times in one world; both estimates moved by one transform: no error.
  const auto a = wiggle(100);
  io::Trajectory b;
  for (const auto& p : a) b.push_back(makePose(p.time_s, p.pose.translation() + Eigen::Vector3d(0, 30, 1), 0.3));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(5, -2, 1);
  auto moved = [&](const io::Trajectory& t, const Eigen::Isometry3d& M) {
    io::Trajectory out = t;
    for (auto& p : out) p.pose = M * p.pose;
    return out;
  };
  auto r = eval::computeJointApe({a, b}, {moved(a, T), moved(b, T)}, 0.01, "se3");
  EXPECT_EQ(r.matched, 200u);
  ASSERT_EQ(r.part.size(), 200u);
  EXPECT_EQ(std::count(r.part.begin(), r.part.end(), size_t{1}), 100);
  EXPECT_LT(r.translation_m.rmse, 1e-9);
  // B placed 2 m off in the joint frame: aligned alone it is perfect, jointly it is not.
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.translation() = Eigen::Vector3d(2, 0, 0);
  r = eval::computeJointApe({a, b}, {moved(a, T), moved(b, off * T)}, 0.01, "se3");
  EXPECT_GT(r.translation_m.rmse, 0.9);
  const auto alone = eval::computeApe(b, moved(b, off * T), eval::associate(b, moved(b, off * T), 0.01), "se3");
  EXPECT_LT(alone.translation_m.rmse, 1e-9);
  EXPECT_THROW(eval::computeJointApe({a}, {a, b}, 0.01, "se3"), core::Error);
}
