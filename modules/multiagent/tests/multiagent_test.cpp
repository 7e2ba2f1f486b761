#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <random>

#include "orbis/core/Error.h"
#include "orbis/map/Atlas.h"
#include "orbis/multiagent/HolisticIndex.h"
#include "orbis/multiagent/InterMapMatcher.h"
#include "orbis/multiagent/MultiAgentParams.h"
#include "orbis/multiagent/Server.h"

using namespace orbis;
using namespace orbis::multiagent;

namespace {

map::Camera camera() {
  map::Camera c;
  c.fx = c.fy = 500;
  c.cx = 320;
  c.cy = 240;
  c.baseline_m = 0.5;
  c.width = 640;
  c.height = 480;
  return c;
}

/** A scene of random points with random ORB-like descriptors. */
struct Scene {
  std::vector<Eigen::Vector3d> points;
  cv::Mat descriptors;
  explicit Scene(size_t n, unsigned seed = 3) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> x(-8, 8), y(-3, 3), z(6, 25);
    descriptors.create(static_cast<int>(n), 32, CV_8U);
    cv::randu(descriptors, 0, 256);
    for (size_t i = 0; i < n; ++i) points.emplace_back(x(rng), y(rng), z(rng));
  }
};

/** A frame seeing the scene from T_cw (world: the scene's), keypoints where points project. */
map::Frame view(const Scene& s, const Eigen::Isometry3d& T_cw, const map::Camera& c, const Eigen::Isometry3d& scene_to_world = Eigen::Isometry3d::Identity()) {
  map::Frame f;
  f.T_cw = T_cw;
  f.has_pose = true;
  cv::Mat rows;
  for (size_t i = 0; i < s.points.size(); ++i) {
    const Eigen::Vector3d x = T_cw * (scene_to_world * s.points[i]);
    if (x.z() < 1) continue;
    const double u = c.fx * x.x() / x.z() + c.cx, v = c.fy * x.y() / x.z() + c.cy;
    if (!c.inImage(u, v)) continue;
    cv::KeyPoint kp(static_cast<float>(u), static_cast<float>(v), 31, 10.0f, 1, 0);
    f.features.keypoints.push_back(kp);
    rows.push_back(s.descriptors.row(static_cast<int>(i)));
    f.depth_m.push_back(x.z());
    f.u_right.push_back(u - c.bf() / x.z());
    f.close.push_back(true);
    f.map_points.push_back(-1);
  }
  f.features.descriptors = rows;
  return f;
}

Eigen::Isometry3d pose(double tx, double ty, double tz, double yaw_deg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(tx, ty, tz);
  return T;
}

/** Two agents' Atlases (map ids 0 and kAgentMapStride) wired to one LoopServer; `insert` adds a
 * keyframe of a frame (with `image` as its left image, so their holistic descriptors agree) to
 * an Atlas's map and announces it. */
struct TwoAgentServer {
  map::Camera cam = camera();
  cv::Mat image = cv::Mat(480, 640, CV_8U);  // (braces would make a 3-element Mat)
  LoopServer server;
  map::Atlas a{0}, b{kAgentMapStride};
  explicit TwoAgentServer(const MultiAgentParams& p) : server(p, backend::BackendParams{}) {
    cv::randu(image, 0, 256);
    server.addAgent(0, "a", a, cam, 1.2);
    server.addAgent(1, "b", b, cam, 1.2);
    a.subscribe([this](const map::Event& e) { server.onEvent(0, e); });
    b.subscribe([this](const map::Event& e) { server.onEvent(1, e); });
  }
  long insert(map::Atlas& atlas, map::Frame f) {
    const int m = atlas.mapIds().empty() ? atlas.createMap() : atlas.currentMap();
    f.left = image.clone();
    auto w = atlas.write(m);
    const long id = w->addKeyFrame(f);
    w->announceKeyFrame(id);
    return id;
  }
};

}  // namespace

TEST(HolisticIndex, EarlyExitBelowTheThresholdAndOtherMapsOnly) {
  HolisticIndex index;
  auto unit = [](std::initializer_list<float> v) {
    Eigen::VectorXf x(static_cast<int>(v.size()));
    int i = 0;
    for (float f : v) x(i++) = f;
    return Eigen::VectorXf(x.normalized());
  };
  index.add({0, 0, 10, 1.0, unit({1, 0, 0}), {}});
  index.add({1, 1000, 20, 2.0, unit({0.9f, 0.1f, 0}), {}});
  index.add({1, 1000, 21, 3.0, unit({0, 1, 0}), {}});
  index.add({1, 1000, 22, 4.0, unit({1, 0.02f, 0}), {}});
  double best = 0;
  // From map 0: its own keyframe 10 is never a candidate; 22 then 20 above 0.9.
  auto c = index.byCosine(unit({1, 0, 0}), 0, 0.9, 5, &best);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(index.entries()[c[0].entry].keyframe, 22);
  EXPECT_EQ(index.entries()[c[1].entry].keyframe, 20);
  EXPECT_NEAR(best, c[0].cosine, 1e-6);
  // The early exit: nothing scores 0.9 against (0, 0, 1).
  c = index.byCosine(unit({0, 0, 1}), 0, 0.9, 5, &best);
  EXPECT_TRUE(c.empty());
  EXPECT_LT(best, 0.9);
  // At most n.
  EXPECT_EQ(index.byCosine(unit({1, 0, 0}), 0, -1, 1).size(), 1u);
}

TEST(InterMapMatcher, RecoversAKnownTransformDespiteOutliers) {
  const auto cam = camera();
  Scene scene(600);
  const Eigen::Isometry3d Tq = pose(0, 0, 0, 0), Tc = pose(1.5, 0.1, -2.0, 8);
  map::Frame fq = view(scene, Tq, cam), fc = view(scene, Tc, cam);
  // 30 % of the candidate's descriptors replaced: wrong or missing matches.
  std::mt19937 rng(5);
  for (int i = 0; i < fc.features.descriptors.rows; i += 3) cv::randu(fc.features.descriptors.row(i), 0, 256);
  map::Map mq(0), mc(1);
  const long q = mq.addKeyFrame(fq), c = mc.addKeyFrame(fc);
  MultiAgentParams p;
  const auto v = verifyPair({&mq.keyframe(q), cam}, {&mc.keyframe(c), cam}, p, 1.2, 1);
  ASSERT_TRUE(v.accepted) << v.verdict << " " << v.orb_matches << " " << v.ransac_inliers;
  const Eigen::Isometry3d expected = Tq * Tc.inverse();  // candidate camera -> query camera
  EXPECT_LT((v.T_query_candidate.translation() - expected.translation()).norm(), 0.01);
  EXPECT_LT(Eigen::AngleAxisd(v.T_query_candidate.linear() * expected.linear().transpose()).angle(), 1e-3);
  EXPECT_GT(v.ransac_inliers, 200);
}

TEST(InterMapMatcher, RefusesUnrelatedViews) {
  const auto cam = camera();
  Scene a(600, 3), b(600, 4);
  map::Map mq(0), mc(1);
  const long q = mq.addKeyFrame(view(a, pose(0, 0, 0, 0), cam)), c = mc.addKeyFrame(view(b, pose(0, 0, 0, 0), cam));
  const auto v = verifyPair({&mq.keyframe(q), cam}, {&mc.keyframe(c), cam}, MultiAgentParams{}, 1.2, 1);
  EXPECT_FALSE(v.accepted);
  EXPECT_LT(v.ransac_inliers, 40);
}

TEST(InterMapMatcher, OrientationHistogramDropsInconsistentRotations) {
  const auto cam = camera();
  Scene scene(400);
  map::Frame fq = view(scene, pose(0, 0, 0, 0), cam), fc = view(scene, pose(0.5, 0, 0, 3), cam);
  // Every third candidate keypoint turned by a random angle (30..330 degrees): those matches
  // spread over many bins, each far below the dominant one, and leave (but for the two next
  // largest bins, which ORB-SLAM's rule keeps).
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> turn(30, 330);
  for (size_t i = 0; i < fc.features.keypoints.size(); i += 3) fc.features.keypoints[i].angle += turn(rng);
  map::Map mq(0), mc(1);
  const long q = mq.addKeyFrame(fq), c = mc.addKeyFrame(fc);
  const auto v = verifyPair({&mq.keyframe(q), cam}, {&mc.keyframe(c), cam}, MultiAgentParams{}, 1.2, 1);
  ASSERT_TRUE(v.accepted);
  const int seen = static_cast<int>(std::min(mq.keyframe(q).features.keypoints.size(), mc.keyframe(c).features.keypoints.size()));
  EXPECT_LT(v.orb_matches, seen * 3 / 4);  // the turned third is gone
  EXPECT_GT(v.orb_matches, seen / 2);
}

TEST(MultiAgentParams, NamesFromStemsMadeUniqueOrGiven) {
  MultiAgentParams p;
  EXPECT_EQ(p.agentNames({"/x/a.rawlog", "/y/a.rawlog", "b.rawlog"}), (std::vector<std::string>{"a", "a_2", "b"}));
  p.names = "north, south";
  EXPECT_EQ(p.agentNames({"a.rawlog", "b.rawlog"}), (std::vector<std::string>{"north", "south"}));
  EXPECT_THROW(p.agentNames({"a.rawlog"}), core::ConfigError);
  p.names = "x, x";
  EXPECT_THROW(p.agentNames({"a.rawlog", "b.rawlog"}), core::ConfigError);
  p.names = "../up, x";
  EXPECT_THROW(p.agentNames({"a.rawlog", "b.rawlog"}), core::ConfigError);
  p.stereo_labels = "STEREO_A, -";
  EXPECT_EQ(p.stereoLabel(0), "STEREO_A");
  EXPECT_EQ(p.stereoLabel(1), "");
  EXPECT_EQ(p.stereoLabel(5), "");
}

TEST(LoopServer, MergesTwoAgentsMapsWithAKnownTransform) {
  // Agent B's world is agent A's moved by G; both see one scene from nearly the same place.
  const auto cam = camera();
  Scene scene(500);
  const Eigen::Isometry3d G = pose(40, 0.5, -12, 70);  // x_B = G x_A
  const Eigen::Isometry3d TA = pose(0, 0, 0, 0), TB_inA = pose(0.8, 0, 0.5, 4);
  const Eigen::Isometry3d TB = TB_inA * G.inverse();  // B's camera pose in B's world
  MultiAgentParams p;
  p.consistency = 1;
  TwoAgentServer t(p);
  // A second keyframe of A makes its map the larger: B's moves.
  t.insert(t.a, view(scene, TA, cam));
  t.insert(t.a, view(scene, pose(-1, 0, 0, 0), cam));
  t.a.flush();
  const long kb = t.insert(t.b, view(scene, TB, cam, G));
  t.b.flush();
  ASSERT_EQ(t.server.merges().size(), 1u) << (t.server.candidates().empty() ? "no candidate" : t.server.candidates().front().verdict);
  EXPECT_EQ(t.server.merges()[0].moved_map, kAgentMapStride);
  EXPECT_EQ(t.server.merges()[0].into_map, 0);
  EXPECT_EQ(t.server.groupOf(kAgentMapStride), 0);
  // B's keyframe is now where it is in A's world, and the merge transform is G^-1.
  const Eigen::Isometry3d after = t.b.read(kAgentMapStride)->keyFramePose(kb);
  EXPECT_LT((after.inverse().translation() - TB_inA.inverse().translation()).norm(), 0.02);
  EXPECT_LT((t.server.merges()[0].T_into_moved.translation() - G.inverse().translation()).norm(), 0.02);
  const auto j = t.server.json();
  EXPECT_EQ(j["merges"].size(), 1u);
  EXPECT_EQ(j["orb_verifications"].get<size_t>(), 2u);  // B's keyframe against A's two
}

TEST(LoopServer, WaitsForConsistentLoopsBeforeMerging) {
  const auto cam = camera();
  Scene scene(500);
  MultiAgentParams p;
  p.consistency = 2;
  TwoAgentServer t(p);
  t.insert(t.a, view(scene, pose(0, 0, 0, 0), cam));
  t.insert(t.b, view(scene, pose(0.3, 0, 0, 2), cam));
  EXPECT_TRUE(t.server.merges().empty());  // one loop: not yet
  t.insert(t.b, view(scene, pose(0.6, 0, 0, 3), cam));
  EXPECT_EQ(t.server.merges().size(), 1u);
}
