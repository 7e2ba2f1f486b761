// Local mapping on synthetic keyframes with exact geometry: two-view triangulation, keyframe
// culling with pose bookkeeping, and the keyframe database.
#include <gtest/gtest.h>

#include <random>

#include "orbis/tracking/LocalMapper.h"
#include "orbis/tracking/Matcher.h"

using namespace orbis;
using namespace orbis::tracking;

namespace {
const Camera kCam{500, 500, 320, 240, 0.5, 640, 480};

struct Scene {
  std::vector<Eigen::Vector3d> points;
  std::vector<cv::Mat> descriptors;
};

Scene makeScene(int n, double min_z, double max_z, uint32_t seed) {
  Scene s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> x(-8, 8), y(-3, 3), z(min_z, max_z);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int i = 0; i < n; ++i) {
    s.points.emplace_back(x(rng), y(rng), z(rng));
    cv::Mat d(1, 32, CV_8U);
    for (int b = 0; b < 32; ++b) d.at<uint8_t>(b) = static_cast<uint8_t>(byte(rng));
    s.descriptors.push_back(d);
  }
  return s;
}

/** A keyframe seeing the scene from T_cw: exact projections at level 0, optionally stereo. */
Frame view(const Scene& s, const Eigen::Isometry3d& T_cw, bool stereo, long id, std::vector<int>* index_of_point) {
  Frame f;
  f.id = id;
  f.T_cw = T_cw;
  f.has_pose = true;
  f.features.descriptors.create(0, 32, CV_8U);
  index_of_point->assign(s.points.size(), -1);
  for (size_t i = 0; i < s.points.size(); ++i) {
    const Eigen::Vector3d c = T_cw * s.points[i];
    if (c.z() <= 0) continue;
    const double u = kCam.fx * c.x() / c.z() + kCam.cx, v = kCam.fy * c.y() / c.z() + kCam.cy;
    if (!kCam.inImage(u, v)) continue;
    (*index_of_point)[i] = static_cast<int>(f.features.keypoints.size());
    f.features.keypoints.emplace_back(cv::Point2f(static_cast<float>(u), static_cast<float>(v)), 31.f, 0.f, 0.f, 0);
    f.features.descriptors.push_back(s.descriptors[i]);
    f.u_right.push_back(stereo ? u - kCam.bf() / c.z() : -1.0);
    f.depth_m.push_back(stereo ? c.z() : -1.0);
    f.close.push_back(stereo && c.z() < 40 * kCam.baseline_m);
  }
  const size_t n = f.size();
  f.map_points.assign(n, -1);
  f.outlier.assign(n, false);
  for (size_t i = 0; i < n; ++i) f.fv[0].push_back(static_cast<int>(i));  // one vocabulary node
  f.bow[0] = 1.0;
  f.buildGrid(kCam);
  return f;
}

Eigen::Isometry3d pose(double x, double z, double yaw_deg) {
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  T_wc.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T_wc.translation() = Eigen::Vector3d(x, 0, z);
  return T_wc.inverse();
}

features::OrbExtractor orb() { return features::OrbExtractor(features::OrbParams{}); }

/** The scene points the first keyframe sees, observed by every keyframe that sees them; then
 * covisibility and point descriptors. */
void addScenePoints(Map& map, const Scene& scene, const std::vector<long>& ids, const std::vector<std::vector<int>>& index,
                    const features::OrbExtractor& extractor) {
  for (size_t i = 0; i < scene.points.size(); ++i) {
    if (index[0][i] < 0) continue;
    const long pid = map.addMapPoint(scene.points[i], ids[0], index[0][i]);
    for (size_t k = 1; k < ids.size(); ++k)
      if (index[k][i] >= 0) map.addObservation(pid, ids[k], index[k][i]);
  }
  for (long id : ids) map.updateConnections(id);
  for (const auto& [id, p] : map.points()) map.updatePoint(id, extractor);
}

/** 30 scene points already mapped in both keyframes, so that they are covisible. */
void addAnchors(Map& map, const Scene& scene, long k1, long k2, const std::vector<int>& idx1, const std::vector<int>& idx2,
                const features::OrbExtractor& extractor) {
  int anchors = 0;
  for (size_t i = 0; i < scene.points.size() && anchors < 30; ++i) {
    if (idx1[i] < 0 || idx2[i] < 0) continue;
    const long pid = map.addMapPoint(scene.points[i], k1, idx1[i]);
    map.addObservation(pid, k2, idx2[i]);
    ++anchors;
  }
  map.updateConnections(k1);
  map.updateConnections(k2);
  for (const auto& [id, p] : map.points()) map.updatePoint(id, extractor);
}
}  // namespace

TEST(LocalMapper, TriangulatesMonocularMatchesExactly) {
  const Scene scene = makeScene(300, 8, 30, 7);
  Map map;
  std::vector<int> idx1, idx2;
  const long k1 = map.addKeyFrame(view(scene, pose(0, 0, 0), false, 0, &idx1));
  const long k2 = map.addKeyFrame(view(scene, pose(2.0, 1.0, 5), false, 1, &idx2));
  const auto extractor = orb();
  addAnchors(map, scene, k1, k2, idx1, idx2, extractor);
  LocalMappingParams lp;
  lp.local_bundle_adjustment = lp.fuse = lp.keyframe_culling = false;
  LocalMapper mapper(lp, kCam, extractor);
  const size_t before = map.points().size();
  const auto stats = mapper.process(map, k2);
  EXPECT_GT(stats.triangulated, 150);
  EXPECT_EQ(map.points().size(), before + static_cast<size_t>(stats.triangulated));
  double worst = 0;
  for (const auto& [id, p] : map.points()) {
    if (p.bad || p.observations.size() != 2) continue;
    const int kp = p.observations.at(k2);
    // The truth: the scene point whose projection became this keypoint.
    const size_t truth = static_cast<size_t>(std::find(idx2.begin(), idx2.end(), kp) - idx2.begin());
    ASSERT_LT(truth, scene.points.size());
    worst = std::max(worst, (p.position - scene.points[truth]).norm() / scene.points[truth].norm());
  }
  EXPECT_LT(worst, 1e-3);  // relative error; keypoints are exact up to float rounding
}

namespace {
/** Two stereo keyframes 3 m apart, driving forward past points 10-40 m away, with pixel noise on
 * every keypoint and right x; the mean signed error of the new points' inverse depths (the
 * quantity a disparity measures without bias) in the new keyframe, in percent, under
 * `new_point_depth`. Positive: too near. */
double meanNewPointInverseDepthErrorPercent(const std::string& mode, int* created) {
  Scene scene = makeScene(1500, 10, 40, 23);
  for (auto& p : scene.points) p.x() *= 1.5;  // wide: rays from 0 to 40 degrees off the axis
  Map map;
  std::vector<int> idx1, idx2;
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 0.3);
  auto noisy = [&](Frame f) {
    for (size_t i = 0; i < f.size(); ++i) {
      auto& k = f.features.keypoints[i];
      k.pt.x += static_cast<float>(noise(rng));
      k.pt.y += static_cast<float>(noise(rng));
      f.u_right[i] += noise(rng);
      const double disparity = k.pt.x - f.u_right[i];
      f.depth_m[i] = disparity > 0 ? kCam.bf() / disparity : -1;
      if (disparity <= 0) f.u_right[i] = -1;
      f.close[i] = f.depth_m[i] > 0 && f.depth_m[i] < 40 * kCam.baseline_m;
    }
    f.buildGrid(kCam);
    return f;
  };
  const long k1 = map.addKeyFrame(noisy(view(scene, pose(0, 0, 0), true, 0, &idx1)));
  const long k2 = map.addKeyFrame(noisy(view(scene, pose(0, 3.0, 0), true, 1, &idx2)));
  const auto extractor = orb();
  addAnchors(map, scene, k1, k2, idx1, idx2, extractor);
  LocalMappingParams lp;
  lp.local_bundle_adjustment = lp.fuse = lp.keyframe_culling = false;
  lp.new_point_depth = mode;
  LocalMapper mapper(lp, kCam, extractor);
  const size_t before = map.points().size();
  *created = mapper.process(map, k2).triangulated;
  const Eigen::Vector3d O2 = map.keyframe(k2).centre();
  double sum = 0;
  int n = 0;
  for (const auto& [id, p] : map.points()) {
    if (static_cast<size_t>(id) < before || p.bad) continue;
    const int kp = p.observations.at(k2);
    const size_t truth = static_cast<size_t>(std::find(idx2.begin(), idx2.end(), kp) - idx2.begin());
    if (truth >= scene.points.size()) continue;
    sum += (scene.points[truth] - O2).norm() / (p.position - O2).norm() - 1;
    ++n;
  }
  return n ? 100 * sum / n : 0;
}
}  // namespace

// ORB-SLAM2 triangulates a stereo-seen point from two keyframes when the rays' measured parallax
// beats the stereo parallax: the noise that widens the parallax also shortens the depth, so the
// chosen points sit too near, and a stereo tracker on them under-measures its motion.
TEST(LocalMapper, NewStereoPointsAreNotBiasedTowardsTheCamera) {
  int parallax_created = 0, stereo_created = 0;
  const double parallax = meanNewPointInverseDepthErrorPercent("parallax", &parallax_created);
  const double stereo = meanNewPointInverseDepthErrorPercent("stereo", &stereo_created);
  ASSERT_GT(parallax_created, 300);
  ASSERT_GT(stereo_created, 300);
  EXPECT_GT(parallax, 0.3) << "the parallax choice should show its bias here; stereo " << stereo;
  EXPECT_LT(std::abs(stereo), 0.5 * std::abs(parallax)) << "parallax " << parallax;
}

TEST(LocalMapper, CullsRedundantKeyFramesAndKeepsTheirPoses) {
  const Scene scene = makeScene(250, 5, 15, 11);
  Map map;
  std::vector<long> ids;
  std::vector<std::vector<int>> index;
  for (int k = 0; k < 6; ++k) {
    std::vector<int> idx;
    ids.push_back(map.addKeyFrame(view(scene, pose(0.05 * k, 0.05 * k, 0.2 * k), true, k, &idx)));
    index.push_back(idx);
  }
  const auto extractor = orb();
  addScenePoints(map, scene, ids, index, extractor);
  std::vector<Eigen::Isometry3d> before;
  for (long id : ids) before.push_back(map.keyframe(id).T_cw);
  LocalMappingParams lp;
  lp.local_bundle_adjustment = lp.fuse = lp.triangulation = false;
  LocalMapper mapper(lp, kCam, extractor);
  const auto stats = mapper.process(map, ids.back());
  EXPECT_GE(stats.culled_keyframes, 1);
  EXPECT_FALSE(map.keyframe(ids.front()).bad);  // the first keyframe anchors the map
  EXPECT_FALSE(map.keyframe(ids.back()).bad);   // the new one is never culled
  for (size_t k = 0; k < ids.size(); ++k) {
    const auto& kf = map.keyframe(ids[k]);
    EXPECT_LT((map.keyFramePose(ids[k]).matrix() - before[k].matrix()).norm(), 1e-9);
    if (!kf.bad) continue;
    EXPECT_TRUE(kf.covisibility.empty());
    for (const auto& [pid, p] : map.points()) EXPECT_EQ(p.observations.count(ids[k]), 0u);
    // A culled keyframe follows corrections of its parent.
    ASSERT_GE(kf.parent, 0);
    Eigen::Isometry3d shift = Eigen::Isometry3d::Identity();
    shift.translation() = Eigen::Vector3d(1, 2, 3);
    const Eigen::Isometry3d parent_new = map.keyframe(kf.parent).T_cw * shift;
    const Eigen::Isometry3d expected = kf.T_c_parent * parent_new;
    map::PoseCorrection c;
    c.map = map.id();
    c.base_generation = map.generation();
    c.keyframes[kf.parent] = {map.keyframe(kf.parent).T_cw, parent_new, 1.0};
    ASSERT_TRUE(map.applyCorrection(c).applied);
    EXPECT_LT((map.keyFramePose(ids[k]).matrix() - expected.matrix()).norm(), 1e-9);
    break;
  }
}

TEST(KeyFrameDatabase, RanksTheKeyFrameWithTheSameWordsFirst) {
  Map map;
  const Scene scene = makeScene(50, 5, 10, 3);
  std::vector<int> idx;
  for (int k = 0; k < 5; ++k) {
    Frame f = view(scene, pose(k, 0, 0), true, k, &idx);
    f.bow.clear();
    for (int w = 0; w < 20; ++w) f.bow[k * 10 + w] = 1.0 / 20;  // neighbours share half their words
    const long id = map.addKeyFrame(f);
    map.addToDatabase(id);
  }
  features::BowVector query;
  for (int w = 0; w < 20; ++w) query[30 + w] = 1.0 / 20;  // the words of keyframe 3
  const auto candidates = map.relocalisationCandidates(query);
  ASSERT_FALSE(candidates.empty());
  EXPECT_EQ(candidates.front(), 3);
  map.setBadKeyFrame(3);
  for (long c : map.relocalisationCandidates(query)) EXPECT_NE(c, 3);
}

TEST(LocalBAProblem, ASolutionBuiltBeforeACorrectionIsDroppedNotApplied) {
  const Scene scene = makeScene(200, 5, 15, 5);
  Map map;
  std::vector<long> ids;
  std::vector<std::vector<int>> index;
  for (int k = 0; k < 4; ++k) {
    std::vector<int> idx;
    // Poses off the truth by a few centimetres: local BA would move them.
    Eigen::Isometry3d T = pose(0.3 * k, 0.1 * k, 1.0 * k);
    ids.push_back(map.addKeyFrame(view(scene, T, true, k, &idx)));
    if (k > 0) {
      Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
      off.translation() = Eigen::Vector3d(0.03, -0.02, 0.04);
      map.setKeyFramePose(ids.back(), off * T);
    }
    index.push_back(idx);
  }
  const auto extractor = orb();
  addScenePoints(map, scene, ids, index, extractor);
  const std::vector<double> inv_sigma2 = inverseLevelSigma2(extractor);

  // Solved without the lock while a correction (a loop closure) moves the whole map by 1 m.
  LocalBAProblem stale = LocalBAProblem::build(ids.back(), map, kCam, inv_sigma2);
  stale.solve(10);
  const core::Sim3 shift(1.0, Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 0, 0));
  ASSERT_TRUE(map.applyCorrection(map::PoseCorrection::wholeMap(map.id(), map.generation(), shift, "test")).applied);
  std::vector<Eigen::Isometry3d> corrected;
  for (long id : ids) corrected.push_back(map.keyframe(id).T_cw);
  const LocalBAStats dropped = stale.apply(map, extractor);
  EXPECT_TRUE(dropped.dropped_stale);
  for (size_t k = 0; k < ids.size(); ++k) EXPECT_TRUE(map.keyframe(ids[k]).T_cw.isApprox(corrected[k], 0)) << k;

  // Built on the corrected map, the same problem applies and moves the keyframes.
  const uint64_t before = map.generation();
  LocalBAProblem fresh = LocalBAProblem::build(ids.back(), map, kCam, inv_sigma2);
  fresh.solve(10);
  const LocalBAStats applied = fresh.apply(map, extractor);
  EXPECT_FALSE(applied.dropped_stale);
  EXPECT_GT(map.generation(), before);
  EXPECT_FALSE(map.keyframe(ids.back()).T_cw.isApprox(corrected.back(), 1e-9));
}

TEST(GlobalBundleAdjustment, RecoversPerturbedKeyFramesWithTheFirstFixed) {
  const Scene scene = makeScene(300, 6, 20, 13);
  Map map;
  std::vector<long> ids;
  std::vector<std::vector<int>> index;
  std::vector<Eigen::Isometry3d> truth;
  for (int k = 0; k < 5; ++k) {
    std::vector<int> idx;
    truth.push_back(pose(0.4 * k, 0.3 * k, 2.0 * k));
    ids.push_back(map.addKeyFrame(view(scene, truth.back(), true, k, &idx)));
    index.push_back(idx);
  }
  const auto extractor = orb();
  addScenePoints(map, scene, ids, index, extractor);
  // Every keyframe but the first moved by a few centimetres and a fraction of a degree.
  for (size_t k = 1; k < ids.size(); ++k) {
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    d.linear() = Eigen::AngleAxisd(0.004 * k, Eigen::Vector3d::UnitY()).toRotationMatrix();
    d.translation() = Eigen::Vector3d(0.03 * k, -0.02, 0.04);
    map.setKeyFramePose(ids[k], d * truth[k]);
  }
  auto ba = LocalBAProblem::buildGlobal(map, kCam, inverseLevelSigma2(extractor));
  ba.solve(20);
  const auto stats = ba.apply(map, extractor);
  EXPECT_FALSE(stats.dropped_stale);
  EXPECT_EQ(stats.keyframes, ids.size());
  for (size_t k = 0; k < ids.size(); ++k)
    EXPECT_LT((map.keyframe(ids[k]).T_cw.inverse().translation() - truth[k].inverse().translation()).norm(), 2e-3) << k;
}
