#include <gtest/gtest.h>

#include "MapTestUtil.h"
#include "orbis/core/Error.h"
#include "orbis/map/Atlas.h"
#include "orbis/map/Constraints.h"

using namespace orbis::map;
using orbis::core::Sim3;

namespace {
/** A map of three keyframes along x, each the reference of two points in front of it. */
struct Scene {
  Atlas atlas;
  int map = atlas.createMap();
  std::vector<long> kfs, points;
  std::vector<EventKind> events;
  Scene() {
    atlas.subscribe([this](const Event& e) { events.push_back(e.kind); });
    auto w = atlas.write(map);
    for (int k = 0; k < 3; ++k) {
      kfs.push_back(w->addKeyFrame(test::frame(k, Eigen::Vector3d(2.0 * k, 0, 0))));
      w->announceKeyFrame(kfs.back());
      for (int i = 0; i < 2; ++i) points.push_back(w->addMapPoint(Eigen::Vector3d(2.0 * k + i, 1, 10), kfs.back(), i));
    }
  }
  Eigen::Vector3d inCamera(long kf, long point) {
    auto r = atlas.read(map);
    return r->keyframe(kf).T_cw * r->point(point).position;
  }
};
}  // namespace

TEST(PoseCorrection, WholeMapSimilarityMovesEverythingAndCounts) {
  Scene s;
  const Sim3 S(2.0, Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix(), {5, -3, 1});
  const Eigen::Vector3d before = s.inCamera(s.kfs[1], s.points[2]);
  const uint64_t g0 = s.atlas.read(s.map)->generation();
  const CorrectionResult r = s.atlas.apply(PoseCorrection::wholeMap(s.map, g0, S, "test"));
  EXPECT_TRUE(r.applied);
  EXPECT_FALSE(r.rebased);
  EXPECT_EQ(r.keyframes, 3u);
  EXPECT_EQ(r.points, 6u);
  EXPECT_TRUE(s.inCamera(s.kfs[1], s.points[2]).isApprox(2.0 * before, 1e-12)) << "a point keeps its image, its depth scales";
  auto map = s.atlas.read(s.map);
  EXPECT_GT(map->generation(), g0);
  EXPECT_EQ(map->corrections(), 1);
  EXPECT_DOUBLE_EQ(map->scaleSince(0, s.kfs[0]), 2.0);
  EXPECT_DOUBLE_EQ(map->scaleSince(1, s.kfs[0]), 1.0);
  EXPECT_TRUE(map->worldChange(0, s.kfs[2]).isApprox(S));
  EXPECT_TRUE(map->keyframe(s.kfs[0]).centre().isApprox(S.apply(Eigen::Vector3d::Zero()), 1e-12));
  EXPECT_EQ(s.events.back(), EventKind::PosesCorrected);
}

TEST(PoseCorrection, AMetricMapRefusesAScale) {
  Scene s;
  s.atlas.write(s.map)->setScaleFixed(true);
  EXPECT_THROW(s.atlas.apply(PoseCorrection::wholeMap(s.map, 0, Sim3(1.5, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()), "t")),
               orbis::core::Error);
  EXPECT_TRUE(s.atlas.apply(PoseCorrection::wholeMap(s.map, 0, Sim3(1.0, Eigen::Matrix3d::Identity(), {1, 0, 0}), "t")).applied);
}

TEST(PoseCorrection, KeyFrameBatchMovesItsKeyFramesAndTheirPointsOnly) {
  Scene s;
  PoseCorrection c;
  c.map = s.map;
  c.base_generation = s.atlas.read(s.map)->generation();
  c.source = "loop";
  PoseCorrection::Entry e;
  e.T_cw_base = s.atlas.read(s.map)->keyframe(s.kfs[2]).T_cw;
  Eigen::Isometry3d T_wc = e.T_cw_base.inverse();
  T_wc.translation() += Eigen::Vector3d(0, 0.5, 0);  // the loop pulls the last keyframe sideways
  T_wc.linear() = Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitY()).toRotationMatrix();
  e.T_cw = T_wc.inverse();
  c.keyframes[s.kfs[2]] = e;
  c.keyframes[12345] = e;  // unknown: skipped
  const Eigen::Vector3d seen_before = s.inCamera(s.kfs[2], s.points[4]);
  const Eigen::Vector3d untouched = s.atlas.read(s.map)->point(s.points[0]).position;
  const CorrectionResult r = s.atlas.apply(c);
  ASSERT_TRUE(r.applied);
  EXPECT_EQ(r.keyframes, 1u);
  EXPECT_EQ(r.skipped_keyframes, 1u);
  EXPECT_EQ(r.points, 2u);
  EXPECT_TRUE(s.inCamera(s.kfs[2], s.points[4]).isApprox(seen_before, 1e-12));
  auto map = s.atlas.read(s.map);
  EXPECT_TRUE(map->keyframe(s.kfs[2]).T_cw.isApprox(e.T_cw, 1e-12));
  EXPECT_TRUE(map->point(s.points[0]).position.isApprox(untouched, 0));
  EXPECT_TRUE(map->worldChange(0, s.kfs[0]).isIdentity());
  EXPECT_FALSE(map->worldChange(0, s.kfs[2]).isIdentity());
}

TEST(PoseCorrection, ABatchOnAnOlderGenerationIsRebasedOnTheNewerPose) {
  Scene s;
  PoseCorrection c;
  c.map = s.map;
  c.base_generation = s.atlas.read(s.map)->generation();
  PoseCorrection::Entry e;
  e.T_cw_base = s.atlas.read(s.map)->keyframe(s.kfs[1]).T_cw;
  Eigen::Isometry3d shift = Eigen::Isometry3d::Identity();
  shift.translation() = Eigen::Vector3d(0, 0, 1);
  e.T_cw = (shift * e.T_cw_base.inverse()).inverse();  // the correction: 1 m up
  c.keyframes[s.kfs[1]] = e;
  // Meanwhile local BA moved the keyframe 0.1 m along x (a newer generation).
  {
    auto w = s.atlas.write(s.map);
    Eigen::Isometry3d T_wc = w->keyframe(s.kfs[1]).T_cw.inverse();
    T_wc.translation().x() += 0.1;
    w->setKeyFramePose(s.kfs[1], T_wc.inverse());
    w->bumpGeneration();
  }
  const CorrectionResult r = s.atlas.apply(c);
  EXPECT_TRUE(r.applied);
  EXPECT_TRUE(r.rebased);
  // Both changes survive: the refinement is not overwritten by the older correction.
  EXPECT_TRUE(s.atlas.read(s.map)->keyframe(s.kfs[1]).centre().isApprox(Eigen::Vector3d(2.1, 0, 1), 1e-12));
}

TEST(Constraints, PositionPriorsReachTheKeyFramesThroughTheSink) {
  Scene s;
  KeyFramePriors local_ba(s.atlas);
  ConstraintHub hub;
  hub.add(&local_ba);
  PositionPrior p;
  p.keyframe = s.kfs[1];
  p.position = Eigen::Vector3d(2, 0, 0.5);
  p.lever_camera = Eigen::Vector3d(0, -1, 0);
  p.sigma = 0.3;
  PositionPrior unknown = p;
  unknown.keyframe = 999;
  const ConstraintResult r = hub.addPositionPriors(s.map, {p, unknown});
  EXPECT_EQ(r.accepted, 1u);
  EXPECT_EQ(r.ignored, 1u);
  {
    auto map = s.atlas.read(s.map);
    const KeyFrame& kf = map->keyframe(s.kfs[1]);
    EXPECT_TRUE(kf.has_position_prior);
    EXPECT_TRUE(kf.prior_position.isApprox(p.position));
    EXPECT_TRUE(kf.prior_lever.isApprox(p.lever_camera));
    EXPECT_DOUBLE_EQ(kf.prior_sigma, 0.3);
  }
  EXPECT_EQ(hub.removePositionPriors(s.map, {s.kfs[1]}).accepted, 1u);
  EXPECT_FALSE(s.atlas.read(s.map)->keyframe(s.kfs[1]).has_position_prior);
  // Gravity priors go on the keyframe (normalised); an unknown keyframe or a zero direction is
  // ignored. Loops are the back-end's: local BA's sink takes none.
  GravityPrior g;
  g.keyframe = s.kfs[1];
  g.down_camera = Eigen::Vector3d(0, 2, 0.1);
  g.sigma_rad = 0.03;
  GravityPrior zero = g;
  zero.down_camera = Eigen::Vector3d::Zero();
  const ConstraintResult gr = hub.addGravityPriors(s.map, {g, zero, GravityPrior{}});
  EXPECT_EQ(gr.accepted, 1u);
  EXPECT_EQ(gr.ignored, 2u);
  {
    auto map = s.atlas.read(s.map);
    const KeyFrame& kf = map->keyframe(s.kfs[1]);
    EXPECT_TRUE(kf.has_gravity_prior);
    EXPECT_TRUE(kf.prior_down_camera.isApprox(g.down_camera.normalized()));
    EXPECT_DOUBLE_EQ(kf.prior_gravity_sigma_rad, 0.03);
  }
  EXPECT_EQ(hub.addLoops(s.map, {LoopConstraint{}}).ignored, 1u);
}

TEST(SpanningTree, TheFirstKeyFrameIsTheRoot) {
  // Two keyframes sharing their points: the second's parent is the first, never the reverse
  // (a 0 <-> 1 cycle would give the pose graph two odometry edges for one pair).
  Atlas atlas;
  const int m = atlas.createMap();
  auto w = atlas.write(m);
  const long a = w->addKeyFrame(test::frame(0, Eigen::Vector3d(0, 0, 0)));
  const long b = w->addKeyFrame(test::frame(1, Eigen::Vector3d(1, 0, 0)));
  for (int i = 0; i < 2; ++i) {
    const long p = w->addMapPoint(Eigen::Vector3d(i, 1, 10), a, i);
    w->addObservation(p, b, i);
  }
  w->updateConnections(b);
  w->updateConnections(a);
  EXPECT_EQ(w->keyframe(b).parent, a);
  EXPECT_EQ(w->keyframe(a).parent, -1);
}
