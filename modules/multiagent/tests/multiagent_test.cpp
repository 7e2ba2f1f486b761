#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <random>

#include "orbis/core/Error.h"
#include "orbis/map/Atlas.h"
#include "orbis/multiagent/HolisticIndex.h"
#include "orbis/multiagent/InterMapMatcher.h"
#include "orbis/multiagent/LidarLinks.h"
#include "orbis/multiagent/MergedMap.h"
#include "orbis/pipeline/MapFile.h"
#include <filesystem>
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

TEST(HolisticIndex, CentredCosineTakesOutWhatEveryPlaceShares) {
  // Every descriptor shares a large common part (sky, road: the first axis) plus a small part of
  // its own: their plain cosines are all near 1, the centred ones tell the places apart.
  HolisticIndex index;
  auto place = [](float a, float b, float c) {
    Eigen::VectorXf x(4);
    x << 5.0f, a, b, c;
    return Eigen::VectorXf(x.normalized());
  };
  index.add({1, 1000, 1, 1.0, place(1, 0, 0), {}});
  index.add({1, 1000, 2, 2.0, place(0, 1, 0), {}});
  index.add({1, 1000, 3, 3.0, place(0, 0, 1), {}});
  index.add({1, 1000, 4, 4.0, place(-1, -1, -1), {}});
  EXPECT_EQ(index.meanCount(), 4u);
  const Eigen::VectorXf query = place(0, 1.1f, 0.05f);  // the second place again
  const auto plain = index.byCosine(query, 0, 0.85, 10);
  EXPECT_EQ(plain.size(), 4u);  // all of them pass a plain 0.85
  const auto centred = index.byCentredCosine(query, 0, 0.5, 10);
  ASSERT_EQ(centred.size(), 1u);
  EXPECT_EQ(index.entries()[centred[0].entry].keyframe, 2);
  EXPECT_GT(centred[0].score, 0.9);
  EXPECT_GT(centred[0].cosine, 0.9);  // the plain cosine is kept beside the score
  EXPECT_TRUE(index.byCentredCosine(query, 1000, -1, 10).empty());  // own map: never
}

TEST(HolisticIndex, StandardScoreKeepsOnlyACandidateThatStandsOutFromEverywhere) {
  // A city whose streets all look alike to the descriptor: 60 keyframes of another map with
  // cosines 0.80-0.86 to the query, and one true revisit at 0.90. Cosine >= 0.8 passes all 61;
  // the standard score (z >= 2) keeps the revisit, and the one look-alike that scores as well.
  HolisticIndex index;
  auto withCosine = [](double c, int k) {
    // Unit vectors at cosine c to e0, spread round it in the (e1, e2) plane.
    const double s = std::sqrt(1 - c * c), a = 0.7 * k;
    Eigen::VectorXf x(3);
    x << static_cast<float>(c), static_cast<float>(s * std::cos(a)), static_cast<float>(s * std::sin(a));
    return x;
  };
  for (int k = 0; k < 60; ++k) index.add({1, 1000, k, 1.0 + k, withCosine(0.80 + 0.001 * k, k), {}});
  index.add({1, 1000, 100, 70.0, withCosine(0.90, 0), {}});
  index.add({1, 1000, 101, 71.0, withCosine(0.90, 3), {}});
  Eigen::VectorXf q(3);
  q << 1, 0, 0;
  EXPECT_EQ(index.byCosine(q, 0, 0.8, 100).size(), 62u);
  const auto c = index.byCosine(q, 0, 0.8, 100, nullptr, {2.0, 30});
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(index.entries()[c[0].entry].keyframe, 100);  // ties by age
  EXPECT_EQ(index.entries()[c[1].entry].keyframe, 101);
  EXPECT_GT(c[0].z, 2.0);
  EXPECT_NEAR(c[0].cosine, 0.90, 1e-5);
  // Fewer other-map keyframes than min_keyframes: the cosine alone.
  EXPECT_EQ(index.byCosine(q, 0, 0.8, 100, nullptr, {2.0, 100}).size(), 62u);
  // Off (min_z = 0): the same as without.
  EXPECT_EQ(index.byCosine(q, 0, 0.8, 100, nullptr, {0.0, 30}).size(), 62u);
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

TEST(InterMapMatcher, ViewsCanShareOnlyWhatBothCamerasSeeFromNearbyDirections) {
  // Cameras looking along +z (optical axis) unless turned about y; 40 m of depth, 60 deg.
  const auto cam = camera();
  auto at = [](double x, double z, double yaw_deg) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(x, 0, z);
    return T;
  };
  auto share = [&](const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double slack_m = 0, double slack_deg = 0) {
    return viewsCanShare(a, cam, b, cam, 40, 60, slack_m, slack_deg);
  };
  EXPECT_TRUE(share(at(0, 0, 0), at(2, 1, 10)));     // side by side
  EXPECT_TRUE(share(at(0, 0, 0), at(0, 30, 0)));     // 30 m ahead on the same street, same way
  EXPECT_FALSE(share(at(0, 0, 0), at(0, 0, 180)));   // back to back
  EXPECT_FALSE(share(at(0, 0, 0), at(0, 20, 180)));  // facing each other: the space between, from opposite sides
  EXPECT_FALSE(share(at(0, 0, 0), at(0, 0, 120)));   // fields of view apart (65 deg wide each)
  // Turned 70 deg: the edges of the fields of view meet (5 deg apart), and 6 deg of slack closes
  // the gap.
  EXPECT_FALSE(share(at(0, 0, 0), at(0, 0, 70)));
  EXPECT_TRUE(share(at(0, 0, 0), at(0, 0, 70), 0, 6));
  EXPECT_FALSE(share(at(0, 0, 0), at(0, 90, 0)));    // beyond the depth of both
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

namespace {
/** A map of keyframes at `poses` over the scene, one map point per scene point seen (its
 * observations in every keyframe that sees it), descriptors and normals updated. */
void buildMap(map::Map& m, const Scene& scene, const std::vector<Eigen::Isometry3d>& poses, const map::Camera& cam,
              const features::OrbExtractor& orb) {
  std::map<size_t, long> point_of;  // scene point -> map point
  for (const auto& T : poses) {
    map::Frame f = view(scene, T, cam);
    f.buildGrid(cam);
    const long kf = m.addKeyFrame(f);
    // view() keeps the scene's order: keypoint j is the j-th visible scene point.
    size_t j = 0;
    for (size_t i = 0; i < scene.points.size(); ++i) {
      const Eigen::Vector3d x = T * scene.points[i];
      if (x.z() < 1) continue;
      const double u = cam.fx * x.x() / x.z() + cam.cx, v = cam.fy * x.y() / x.z() + cam.cy;
      if (!cam.inImage(u, v)) continue;
      auto it = point_of.find(i);
      if (it == point_of.end()) point_of[i] = m.addMapPoint(scene.points[i], kf, static_cast<int>(j));
      else m.addObservation(it->second, kf, static_cast<int>(j));
      ++j;
    }
  }
  for (const auto& [i, pid] : point_of) m.updatePoint(pid, orb);
  for (const auto& [id, kf] : m.keyframes()) m.updateConnections(id);
}
}  // namespace

TEST(MergedMap, FusesTheAgentsDuplicatePointsAndWeldsTheirCovisibility) {
  // Two agents' maps of one scene, already in one frame (after a merge): A's three keyframes and
  // B's two each made their own points for the same scene points. The merged map keeps every
  // keyframe with new ids, fuses the duplicates and links the agents' keyframes.
  const auto cam = camera();
  const Scene scene(400);
  const features::OrbExtractor orb{features::OrbParams{}};
  map::Atlas a{0}, b{kAgentMapStride};
  const int ma = a.createMap(), mb = b.createMap();
  buildMap(*a.write(ma), scene, {pose(0, 0, 0, 0), pose(-1, 0, 0, 0), pose(-2, 0, 0, 2)}, cam, orb);
  buildMap(*b.write(mb), scene, {pose(0.3, 0, 0.2, 1), pose(-0.7, 0, 0.2, -1)}, cam, orb);
  // A far keyframe of B that must not be fused with anything (beyond fuse_radius_m).
  {
    auto w = b.write(mb);
    map::Frame f = view(scene, pose(0, 0, 0, 0), cam);
    f.T_cw = pose(0, 0, 0, 0) * Eigen::Isometry3d(Eigen::Translation3d(-100, 0, 0));
    f.buildGrid(cam);
    w->addKeyFrame(f);
  }
  const auto ra = a.read(ma), rb = b.read(mb);
  const size_t na = ra->goodPoints(), nb = rb->goodPoints();
  ASSERT_GT(na, 150u);
  MultiAgentParams p;
  map::Atlas out{2 * kAgentMapStride};
  int id = -1;
  const MergedMapStats st = buildMergedMap({{"A", &*ra}, {"B", &*rb}}, cam, orb, p, out, id);
  EXPECT_EQ(id, 2 * kAgentMapStride);
  EXPECT_EQ(st.keyframes, 6u);
  EXPECT_EQ(st.points_copied, na + nb);
  // Nearly every one of B's points is one of A's: the merged map has about A's count.
  EXPECT_LT(st.points, na + nb / 5) << st.json().dump();
  EXPECT_GE(st.points, na - na / 20);
  EXPECT_GT(st.covisibility_across, 0u);
  EXPECT_EQ(st.keyframe_pairs, 2u * 3u);  // B's two near keyframes, each against A's three
  {
  const auto m = out.read(id);
  // A point of the merged map seen by both agents: A's keyframes come first (ids), B's after.
  const long first_b = std::next(m->keyframes().begin(), 3)->first;
  size_t shared = 0;
  for (const auto& [pid, pt] : m->points()) {
    if (pt.bad) continue;
    bool by_a = false, by_b = false;
    for (const auto& [kf, idx] : pt.observations) (kf < first_b ? by_a : by_b) = true;
    shared += by_a && by_b;
  }
  EXPECT_GT(shared, na * 3 / 4);
  // The spanning tree: the first keyframe is the root; every other's parent is an earlier one.
  for (const auto& [kid, kf] : m->keyframes()) {
    if (kid == m->keyframes().begin()->first) EXPECT_EQ(kf.parent, -1);
    else EXPECT_TRUE(kf.parent >= 0 && kf.parent < kid) << kid << " -> " << kf.parent;
  }
  }
  // The map file holds it, and reads back.
  const std::string path = (std::filesystem::temp_directory_path() / "orbis_merged_map_test.orbismap").string();
  pipeline::MapFileSource src;
  src.atlas = &out;
  src.current_map = id;
  src.camera = cam;
  pipeline::saveMapFile(path, src);
  const auto file = pipeline::MapFile::read(path);
  map::Atlas back{file.firstMapId()};
  file.loadInto(back);
  ASSERT_TRUE(back.hasMap(id));
  EXPECT_EQ(back.read(id)->keyframes().size(), 6u);
  EXPECT_EQ(back.read(id)->goodPoints(), st.points);
  std::filesystem::remove(path);
}

TEST(LoopServer, AnOnnxNetworkAsTheHolisticDescriptorMergesAndAMissingModelIsRefused) {
  // CALC-CSLAM's own descriptor is a network: [multiagent] descriptor = onnx runs the user's
  // model on each keyframe's image. Here the appearance tests' block-mean network (made with
  // Debian's python3-onnx); the same scene seen by both agents merges their maps as with HOG.
  std::string py;
  for (const char* c : {"/usr/bin/python3", "python3"})
    if (std::system((std::string(c) + " -c 'import onnx' > /dev/null 2>&1").c_str()) == 0) {
      py = c;
      break;
    }
  if (py.empty()) {
    std::fprintf(stderr, "\n*** SKIPPING: python3-onnx not installed (scripts/setup.sh installs it) ***\n\n");
    GTEST_SKIP() << "python3-onnx not installed";
  }
  const auto dir = std::filesystem::temp_directory_path() / ("orbis_ma_onnx_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string model = (dir / "net.onnx").string();
  ASSERT_EQ(std::system((py + " " + ORBIS_SOURCE_DIR + "/modules/appearance/tests/make_onnx.py " + model + " 1 120 160 8").c_str()), 0);
  MultiAgentParams p;
  p.consistency = 1;
  p.descriptor = "onnx";
  p.onnx_file = model;
  p.min_cosine = 0.9;
  {
    const auto cam = camera();
    Scene scene(500);
    const Eigen::Isometry3d G = pose(40, 0.5, -12, 70);
    const Eigen::Isometry3d TB = pose(0.8, 0, 0.5, 4) * G.inverse();
    TwoAgentServer t(p);
    t.insert(t.a, view(scene, pose(0, 0, 0, 0), cam));
    t.insert(t.a, view(scene, pose(-1, 0, 0, 0), cam));
    t.a.flush();
    t.insert(t.b, view(scene, TB, cam, G));
    t.b.flush();
    ASSERT_EQ(t.server.merges().size(), 1u) << (t.server.candidates().empty() ? "no candidate" : t.server.candidates().front().verdict);
    EXPECT_NEAR(t.server.candidates().front().cosine, 1.0, 1e-5);  // the same image: the same network output
  }
  p.onnx_file = (dir / "missing.onnx").string();
  try {
    LoopServer server(p, backend::BackendParams{});
    FAIL() << "a missing model was accepted";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing.onnx"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

namespace {
/** A street along x (facades at y = +-8 m with doorway recesses every 10 m, a side street, posts
 * and the ground) as a spinning LiDAR at `T_w_sensor` samples it within 25 m: points in the
 * sensor frame, another random sampling per scan. */
std::vector<Eigen::Vector3f> streetScan(const Eigen::Isometry3d& T_w_sensor, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 0.02);
  std::vector<Eigen::Vector3f> out;
  const Eigen::Isometry3d T_sensor_w = T_w_sensor.inverse();
  const Eigen::Vector3d c = T_w_sensor.translation();
  auto add = [&](double x, double y, double z) {
    const Eigen::Vector3d w(x + n(rng), y + n(rng), z + n(rng));
    if ((w - c).head<2>().norm() <= 25) out.push_back((T_sensor_w * w).cast<float>());
  };
  for (int i = 0; i < 3000; ++i) add(c.x() - 25 + 50 * u(rng), -8 + 16 * u(rng), -1.9);
  for (int side = -1; side <= 1; side += 2)
    for (int i = 0; i < 4000; ++i) {
      const double x = c.x() - 25 + 50 * u(rng), z = -1.9 + 8 * u(rng);
      if (side > 0 && std::fmod(x + 1000, 60) < 8) continue;  // side streets
      const bool recess = std::fmod(x + 1000, 10) < 3;
      add(x, side * (recess ? 9.5 : 8.0), z);
    }
  // The doorways' side walls (what fixes the motion along the street).
  for (double x = std::floor((c.x() - 25) / 10) * 10; x < c.x() + 25; x += 10)
    for (double edge : {0.0, 3.0})
      for (int side = -1; side <= 1; side += 2)
        for (int k = 0; k < 150; ++k) add(x + edge, side * (8.0 + 1.5 * u(rng)), -1.9 + 8 * u(rng));
  for (double x = std::floor((c.x() - 25) / 7) * 7; x < c.x() + 25; x += 7)
    for (int k = 0; k < 60; ++k) {
      const double a = 6.2832 * u(rng);
      add(x + 0.15 * std::cos(a), 6.5 + 0.15 * std::sin(a), -1.9 + 3 * u(rng));
    }
  return out;
}

Eigen::Isometry3d planar(double x, double y, double yaw_deg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 0);
  return T;
}
}  // namespace

TEST(LidarLinks, RegisterTwoAgentsPassingInOppositeDirectionsAndRecoverTheirTrueOffset) {
  // Agent 0 drives +x, agent 1 drives -x along the same street; one scan per keyframe, the
  // sensor 1 m ahead of the keyframe's camera. Agent 1's estimated poses are off by 0.8 m and
  // 2 deg (its merge was imprecise); the links must give the true relative poses.
  Eigen::Isometry3d T_kf_sensor = Eigen::Isometry3d::Identity();
  T_kf_sensor.translation() = Eigen::Vector3d(1, 0, 0);
  std::map<long, Eigen::Isometry3d> truth, estimate;
  std::map<int, std::vector<pipeline::AnchoredScan>> scans;
  const Eigen::Isometry3d error = planar(0.6, -0.5, 2.0);
  for (int agent = 0; agent < 2; ++agent)
    for (int k = 0; k < 12; ++k) {
      const long id = agent * 1000 + k;
      const double x = agent == 0 ? 5.0 * k : 55.0 - 5.0 * k;
      truth[id] = planar(x, agent == 0 ? -2.0 : 2.0, agent == 0 ? 0.0 : 180.0);
      estimate[id] = agent == 0 ? truth[id] : error * truth[id];
      pipeline::AnchoredScan sc;
      sc.time_s = 100 + k;
      sc.map = agent * 1000;
      sc.keyframe = id;
      sc.T_keyframe_sensor = T_kf_sensor;
      sc.points = streetScan(truth[id] * T_kf_sensor, static_cast<unsigned>(id + 7));
      scans[agent].push_back(std::move(sc));
    }
  MultiAgentParams p;
  p.lidar_submap_scans = 1;
  p.lidar_sequential_m = 0;  // between the agents only (SequentialLinks... tests those)
  LidarLinkStats stats;
  const auto links = lidarLinks(scans, [&](long id) -> std::optional<Eigen::Isometry3d> { return estimate.at(id); }, p, stats);
  ASSERT_GE(links.size(), 4u) << stats.json().dump();
  EXPECT_EQ(stats.same_agent, 0u);  // 12 s of one agent: no revisit
  for (const auto& l : links) {
    EXPECT_EQ(l.agent_from, 0);
    EXPECT_EQ(l.agent_to, 1);
    const Eigen::Isometry3d T_true = truth.at(l.from).inverse() * truth.at(l.to);
    const Eigen::Isometry3d d = T_true.inverse() * l.T_from_to;
    EXPECT_LT(d.translation().norm(), 0.05) << l.from << " -> " << l.to << ": " << d.translation().transpose();
    EXPECT_LT(Eigen::AngleAxisd(d.linear()).angle() * 180 / M_PI, 0.2);
    EXPECT_GT(l.correction_m, 0.3);  // it did correct the merge's error
  }
  // A gate below the estimate's 0.8 m error: every link refused, none bent into a wrong one.
  p.lidar_gate_m = 0.2;
  LidarLinkStats gated;
  EXPECT_TRUE(lidarLinks(scans, [&](long id) -> std::optional<Eigen::Isometry3d> { return estimate.at(id); }, p, gated).empty());
  EXPECT_GT(gated.gated, 0u);
}

namespace {
/** One agent driving +x along streetScan's street, a keyframe (and its scan, the sensor 1 m
 * ahead) every 5 m; its estimated path is 3 % short, as a pose source with a scale error gives
 * it. Keyframes from `new_map_at` on are in a second map. */
struct ShortPath {
  Eigen::Isometry3d T_kf_sensor = Eigen::Isometry3d::Identity();
  std::map<long, Eigen::Isometry3d> truth, estimate;
  std::map<int, std::vector<pipeline::AnchoredScan>> scans;
  explicit ShortPath(int keyframes, int new_map_at = 1 << 20) {
    T_kf_sensor.translation() = Eigen::Vector3d(1, 0, 0);
    for (int k = 0; k < keyframes; ++k) {
      const long id = k;
      truth[id] = planar(5.0 * k, 0, 0);
      estimate[id] = planar(0.97 * 5.0 * k, 0, 0);
      pipeline::AnchoredScan sc;
      sc.time_s = 100 + k;
      sc.map = k < new_map_at ? 0 : 1;
      sc.keyframe = id;
      sc.T_keyframe_sensor = T_kf_sensor;
      sc.points = streetScan(truth[id] * T_kf_sensor, static_cast<unsigned>(id + 3));
      scans[0].push_back(std::move(sc));
    }
  }
};
}  // namespace

TEST(LidarLinks, SequentialLinksGiveTheTrueLengthOfAPathEstimatedTooShort) {
  // Links every 10 m of estimated travel (three keyframes: 14.55 m estimated, 15 m true), in a
  // chain (each link starts where the last one ended), none across the change of map.
  const ShortPath path(12, 8);
  MultiAgentParams p;
  p.lidar_submap_scans = 0;  // (a submap placed by the short path would carry its error into the ICP)
  p.lidar_sequential_m = 10;
  LidarLinkStats stats;
  const auto links = lidarLinks(path.scans, [&](long id) -> std::optional<Eigen::Isometry3d> { return path.estimate.at(id); }, p, stats);
  // Map 0 holds keyframes 0-7: links 0 -> 3 -> 6; map 1 holds 8-11: 8 -> 11.
  ASSERT_EQ(links.size(), 3u) << stats.json().dump();
  EXPECT_EQ(stats.sequential, 3u);
  EXPECT_EQ(stats.same_agent, 0u);  // 12 s: no revisit
  const std::vector<std::pair<long, long>> expected{{0, 3}, {3, 6}, {8, 11}};
  for (size_t i = 0; i < links.size(); ++i) {
    const auto& l = links[i];
    EXPECT_TRUE(l.sequential);
    EXPECT_EQ(std::make_pair(l.from, l.to), expected[i]);
    const Eigen::Isometry3d T_true = path.truth.at(l.from).inverse() * path.truth.at(l.to);
    EXPECT_LT((l.T_from_to.translation() - T_true.translation()).norm(), 0.05) << l.from << " -> " << l.to << ": "
                                                                               << l.T_from_to.translation().transpose();
    EXPECT_GT(l.correction_m, 0.3);  // the 0.45 m the estimate lacks
  }
  // Off: no sequential link.
  p.lidar_sequential_m = 0;
  LidarLinkStats off;
  EXPECT_TRUE(lidarLinks(path.scans, [&](long id) -> std::optional<Eigen::Isometry3d> { return path.estimate.at(id); }, p, off).empty());
}

TEST(LoopServer, SequentialLidarLinksGiveALoneMapItsTrueScale) {
  // A lone map whose path the pose source made 3 % short: in the joint graph, its spanning tree
  // (the short path) and the sequential LiDAR links; the LiDAR wins.
  const ShortPath path(12);
  MultiAgentParams p;
  p.lidar_submap_scans = 0;
  p.lidar_sequential_m = 10;
  TwoAgentServer t(p);
  std::vector<long> ids;
  for (int k = 0; k < 12; ++k) {
    map::Frame f;
    f.T_cw = path.estimate.at(k).inverse();
    f.has_pose = true;
    ids.push_back(t.insert(t.a, f));
    if (k > 0) t.a.write(0)->keyframe(ids.back()).parent = ids[ids.size() - 2];
  }
  t.a.flush();
  std::vector<pipeline::AnchoredScan> scans = path.scans.at(0);
  for (size_t k = 0; k < scans.size(); ++k) scans[k].keyframe = ids[k];
  t.server.setLidarScans(0, scans);
  t.server.finish();
  const auto j = t.server.json();
  ASSERT_EQ(j["joint_optimisation"]["groups"].size(), 1u) << j["joint_optimisation"].dump();
  EXPECT_EQ(j["joint_optimisation"]["groups"][0]["lidar_links"]["sequential"].get<size_t>(), 3u);
  // The links chain keyframes 0 -> 3 -> 6 -> 9 (45 m true, 43.65 m estimated); 9 -> 11 has no
  // link (9.7 m of estimated travel) and keeps the pose source's 3 %.
  const auto r = t.a.read(0);
  auto centre = [&](size_t k) -> Eigen::Vector3d { return r->keyFramePose(ids[k]).inverse().translation(); };
  EXPECT_NEAR((centre(9) - centre(0)).norm(), 45.0, 0.1);
  EXPECT_NEAR((centre(11) - centre(9)).norm(), 9.7, 0.1);
}

TEST(LoopServer, AMergeWhoseLidarScansDoNotRegisterIsUndone) {
  // The merge of MergesTwoAgentsMapsWithAKnownTransform, but the agents' LiDAR scans show two
  // different places: agent A a street, agent B a cloud of scattered points that no surface of
  // A's fits. The LiDAR check finds the merge suspect and undoes it (or, told not to, keeps it).
  for (bool undo : {true, false}) {
    SCOPED_TRACE(undo ? "undo" : "keep");
    const auto cam = camera();
    Scene scene(500);
    const Eigen::Isometry3d G = pose(40, 0.5, -12, 70);
    const Eigen::Isometry3d TB = pose(0.8, 0, 0.5, 4) * G.inverse();
    MultiAgentParams p;
    p.consistency = 1;
    p.merge_check_min_pairs = 1;
    p.lidar_link_spacing_m = 0;
    p.lidar_submap_scans = 0;
    p.undo_suspect_merges = undo;
    TwoAgentServer t(p);
    const long ka0 = t.insert(t.a, view(scene, pose(0, 0, 0, 0), cam));
    const long ka1 = t.insert(t.a, view(scene, pose(-1, 0, 0, 0), cam));
    t.a.flush();
    const long kb = t.insert(t.b, view(scene, TB, cam, G));
    t.b.flush();
    ASSERT_EQ(t.server.merges().size(), 1u);
    const Eigen::Isometry3d merged_pose = t.b.read(kAgentMapStride)->keyFramePose(kb);
    auto scan = [&](int map, long kf, std::vector<Eigen::Vector3f> pts) {
      pipeline::AnchoredScan sc;
      sc.time_s = 100;
      sc.map = map;
      sc.keyframe = kf;
      sc.points = std::move(pts);
      return sc;
    };
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-20, 20);
    std::vector<Eigen::Vector3f> scattered;
    for (int i = 0; i < 6000; ++i) scattered.emplace_back(u(rng), 0.2f * u(rng), u(rng));
    t.server.setLidarScans(0, {scan(0, ka0, streetScan(Eigen::Isometry3d::Identity(), 1)), scan(0, ka1, streetScan(Eigen::Isometry3d::Identity(), 2))});
    t.server.setLidarScans(1, {scan(kAgentMapStride, kb, scattered)});
    t.server.finish();
    const auto j = t.server.json();
    const auto& check = j["joint_optimisation"]["groups"][0]["lidar_links"]["merge_check"];
    EXPECT_TRUE(check["suspect"].get<bool>()) << check.dump();
    EXPECT_EQ(check["registered"].get<size_t>(), 0u);
    const Eigen::Isometry3d after = t.b.read(kAgentMapStride)->keyFramePose(kb);
    if (undo) {
      EXPECT_TRUE(t.server.merges()[0].undone);
      EXPECT_TRUE(j["merges"][0]["undone"].get<bool>());
      EXPECT_EQ(t.server.mergesKept(), 0u);
      EXPECT_EQ(t.server.groupOf(kAgentMapStride), kAgentMapStride);  // its own group again
      EXPECT_LT((after.matrix() - TB.matrix()).norm(), 1e-9);         // back in B's own world
      EXPECT_EQ(t.server.candidates()[t.server.merges()[0].loop].verdict, "merge undone (LiDAR check)");
      EXPECT_EQ(t.server.acceptedCandidates(), 0u);
    } else {
      EXPECT_FALSE(t.server.merges()[0].undone);
      EXPECT_EQ(t.server.mergesKept(), 1u);
      EXPECT_EQ(t.server.groupOf(kAgentMapStride), 0);
      EXPECT_LT((after.inverse().translation() - merged_pose.inverse().translation()).norm(), 0.5);  // still in A's world
    }
  }
}

TEST(LoopServer, CandidatesOutOfReachInTheMergedFrameAreNotMatched) {
  // After the merge of MergesTwoAgentsMapsWithAKnownTransform, agent B adds a keyframe 150 m
  // from every keyframe of A in the merged frame, whose image is the same as theirs (cosine 1).
  // No verification could give a loop the gate accepts: with the reach check they are not matched.
  for (bool reach : {true, false}) {
    SCOPED_TRACE(reach ? "reach check" : "no reach check");
    const auto cam = camera();
    Scene scene(500);
    const Eigen::Isometry3d G = pose(40, 0.5, -12, 70);
    MultiAgentParams p;
    p.consistency = 1;
    p.reach_check = reach;
    TwoAgentServer t(p);
    t.insert(t.a, view(scene, pose(0, 0, 0, 0), cam));
    t.insert(t.a, view(scene, pose(-1, 0, 0, 0), cam));
    t.a.flush();
    t.insert(t.b, view(scene, pose(0.8, 0, 0.5, 4) * G.inverse(), cam, G));
    t.b.flush();
    ASSERT_EQ(t.server.merges().size(), 1u);
    const size_t before = t.server.json()["orb_verifications"].get<size_t>();
    // B's map is in A's world now (the tracker goes on there): a camera at (150, 0, 0).
    t.insert(t.b, view(scene, pose(-150, 0, 0, 0), cam));
    t.b.flush();
    const auto j = t.server.json();
    const size_t after = j["orb_verifications"].get<size_t>();
    if (reach) {
      EXPECT_EQ(after, before);
      EXPECT_EQ(j["out_of_reach"].get<size_t>(), 2u);
      EXPECT_EQ(t.server.candidates().back().verdict, "out of reach in the merged frame");
    } else {
      EXPECT_EQ(after, before + 2);
      EXPECT_EQ(j["out_of_reach"].get<size_t>(), 0u);
    }
  }
}

TEST(LoopServer, AMapAloneIsCorrectedByItsOwnLidarRevisit) {
  // Agent A passes one street twice, 40 s apart; its second keyframe is estimated 0.35 m and
  // 1 deg off. No other agent is met, yet the LiDAR revisit link corrects it at the end.
  MultiAgentParams p;
  p.lidar_submap_scans = 0;
  TwoAgentServer t(p);
  const Eigen::Isometry3d truth0 = planar(0, 0, 0), truth1 = planar(0.5, 0, 0), estimate1 = planar(0.8, 0.2, 1.0);
  map::Frame f0, f1;
  f0.T_cw = truth0.inverse();
  f1.T_cw = estimate1.inverse();
  f0.has_pose = f1.has_pose = true;
  const long k0 = t.insert(t.a, f0), k1 = t.insert(t.a, f1);
  t.a.flush();
  auto scan = [&](long kf, double time_s, const Eigen::Isometry3d& T_w_sensor, unsigned seed) {
    pipeline::AnchoredScan sc;
    sc.time_s = time_s;
    sc.map = 0;
    sc.keyframe = kf;
    sc.points = streetScan(T_w_sensor, seed);
    return sc;
  };
  t.server.setLidarScans(0, {scan(k0, 100, truth0, 1), scan(k1, 140, truth1, 2)});
  t.server.finish();
  const auto j = t.server.json();
  ASSERT_EQ(j["joint_optimisation"]["groups"].size(), 1u) << j["joint_optimisation"].dump();
  EXPECT_EQ(j["joint_optimisation"]["groups"][0]["lidar_links"]["same_agent"].get<size_t>(), 1u);
  const Eigen::Isometry3d after0 = t.a.read(0)->keyFramePose(k0).inverse(), after1 = t.a.read(0)->keyFramePose(k1).inverse();
  const Eigen::Isometry3d rel = after0.inverse() * after1, rel_true = truth0.inverse() * truth1;
  EXPECT_LT((rel.translation() - rel_true.translation()).norm(), 0.05) << rel.translation().transpose();
  EXPECT_LT(Eigen::AngleAxisd(rel.linear() * rel_true.linear().transpose()).angle() * 180 / M_PI, 0.2);
}

TEST(LoopServer, TheLidarCheckJudgesAMergeOnThePairsNearItOnly) {
  // A true merge: near it, the two agents' scans show the same street and register. Far from
  // it (200 m on), drift has put them out of register (here: B's scans there show scattered
  // points). Three far pairs fail against two near ones that register: judged on every pair the
  // merge would be suspect; judged near it, it stands.
  const auto cam = camera();
  Scene scene(500);
  const Eigen::Isometry3d G = pose(40, 0.5, -12, 70);
  MultiAgentParams p;
  p.consistency = 1;
  p.merge_check_min_pairs = 1;
  p.lidar_link_spacing_m = 0;
  p.lidar_submap_scans = 0;
  TwoAgentServer t(p);
  const long a0 = t.insert(t.a, view(scene, pose(0, 0, 0, 0), cam));
  const long a1 = t.insert(t.a, view(scene, pose(-1, 0, 0, 0), cam));
  t.a.flush();
  const long b0 = t.insert(t.b, view(scene, pose(0.8, 0, 0.5, 4) * G.inverse(), cam, G));
  t.b.flush();
  ASSERT_EQ(t.server.merges().size(), 1u);
  std::vector<long> a_far, b_far;
  for (int k = 0; k < 3; ++k) a_far.push_back(t.insert(t.a, view(scene, pose(-200 - 20.0 * k, 0, 0, 0), cam)));
  for (int k = 0; k < 3; ++k) b_far.push_back(t.insert(t.b, view(scene, pose(-201 - 20.0 * k, 0, 0, 0), cam)));
  t.a.flush();
  t.b.flush();
  // Each scan's sensor placed at S (merged frame) through its keyframe's current pose.
  auto scan = [&](map::Atlas& atlas, int map, long kf, double time_s, const Eigen::Isometry3d& S, std::vector<Eigen::Vector3f> pts) {
    pipeline::AnchoredScan sc;
    sc.time_s = time_s;
    sc.map = map;
    sc.keyframe = kf;
    sc.T_keyframe_sensor = atlas.read(map)->keyFramePose(kf) * S;
    sc.points = std::move(pts);
    return sc;
  };
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-20, 20);
  auto scattered = [&] {
    std::vector<Eigen::Vector3f> v;
    for (int i = 0; i < 6000; ++i) v.emplace_back(u(rng), 0.2f * u(rng), u(rng));
    return v;
  };
  std::vector<pipeline::AnchoredScan> sa, sb;
  sa.push_back(scan(t.a, 0, a0, 100, planar(0, 0, 0), streetScan(planar(0, 0, 0), 1)));
  sa.push_back(scan(t.a, 0, a1, 101, planar(1, 0, 0), streetScan(planar(1, 0, 0), 2)));
  sb.push_back(scan(t.b, kAgentMapStride, b0, 100, planar(0.5, 0.3, 0), streetScan(planar(0.5, 0.3, 0), 3)));
  for (int k = 0; k < 3; ++k) {
    const Eigen::Isometry3d S = planar(200 + 20.0 * k, 0, 0);
    sa.push_back(scan(t.a, 0, a_far[static_cast<size_t>(k)], 110 + k, S, streetScan(S, 10 + static_cast<unsigned>(k))));
    sb.push_back(scan(t.b, kAgentMapStride, b_far[static_cast<size_t>(k)], 110 + k, planar(201 + 20.0 * k, 0, 0), scattered()));
  }
  t.server.setLidarScans(0, sa);
  t.server.setLidarScans(1, sb);
  t.server.finish();
  const auto j = t.server.json();
  const auto& g = j["joint_optimisation"]["groups"][0];
  const auto& round0 = g["lidar_links"]["rounds"][0];
  EXPECT_EQ(round0["proposed_between_agents"].get<size_t>(), 5u) << round0.dump();
  EXPECT_EQ(round0["between_agents"].get<size_t>(), 2u) << round0.dump();  // the two near ones
  const auto& check = g["lidar_links"]["merge_check"];
  EXPECT_EQ(check["pairs"].get<size_t>(), 2u) << check.dump();
  EXPECT_EQ(check["registered"].get<size_t>(), 2u);
  EXPECT_FALSE(check["suspect"].get<bool>());
  EXPECT_FALSE(t.server.merges()[0].undone);
  EXPECT_EQ(t.server.mergesKept(), 1u);
}
