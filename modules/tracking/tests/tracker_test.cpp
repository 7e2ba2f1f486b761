// The tracker on simulated stereo with exact ground truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>

#include <opencv2/imgproc.hpp>

#include "orbis/core/Error.h"
#include "orbis/sim/Simulator.h"
#include "orbis/tracking/Tracker.h"

using namespace orbis;

namespace {
/** The default simulated city seen by the default stereo rig, rendered frame by frame. */
struct SimRig {
  sim::SimConfig c;
  sim::World world = sim::buildWorld(c);
  sim::Route route = sim::buildRoute(c);
  sim::CameraModel cam_model = sim::cameraModel(c.camera);
  sim::Renderer renderer{world, cam_model};
  sim::Lighting light = sim::lighting(c.photometry);
  Eigen::Isometry3d T_bl = sim::cameraMount(c.camera);
  tracking::Camera cam{cam_model.fx, cam_model.fy, cam_model.cx, cam_model.cy, c.camera.baseline_m, cam_model.width, cam_model.height};
  features::OrbExtractor orb{[] {
    features::OrbParams op;
    op.features = 1200;
    return op;
  }()};
  features::StereoMatcher stereo{features::StereoParams{}, orb};
  Eigen::Isometry3d T_w0 = route.at(0).pose() * T_bl;  // the estimate starts at identity

  /** Frame `id` stamped `stamp`, rendered at the route pose of time `pose_time`. */
  tracking::Frame frame(long id, double stamp, double pose_time) const {
    const Eigen::Isometry3d T_wl = route.at(pose_time).pose() * T_bl;
    Eigen::Isometry3d T_lr = Eigen::Isometry3d::Identity();
    T_lr.translation().x() = c.camera.baseline_m;
    sim::RenderResult L, R;
    renderer.render(T_wl, light, L);
    renderer.render(T_wl * T_lr, light, R);
    sim::Random rng = sim::Random::derived(1, 9, static_cast<uint64_t>(id));
    const cv::Mat left = sim::exposeImage(L.radiance, 1.0, 1.0, 2.0, rng), right = sim::exposeImage(R.radiance, 1.0, 1.0, 2.0, rng);
    return tracking::makeStereoFrame(id, stamp, left, right, cam, orb, stereo);
  }
  /** The true left-camera pose at `t` in the estimate's frame. */
  Eigen::Isometry3d truth(double t) const { return T_w0.inverse() * route.at(t).pose() * T_bl; }
};
}  // namespace

TEST(Tracker, FollowsASimulatedCarWithinBounds) {
  const SimRig rig;
  tracking::Tracker tracker(tracking::TrackingParams{}, rig.cam, rig.orb);
  double worst = 0, last_err = 0;
  int keyframes = 0, ok = 0;
  std::vector<int> inliers;
  const int frames = 120;  // 12 s at 10 Hz, through the first corner
  for (int i = 0; i < frames; ++i) {
    const double t = i / rig.c.camera.rate_hz;
    const auto res = tracker.track(rig.frame(i, t, t));
    if (res.state == tracking::TrackingState::Ok) ++ok;
    if (res.keyframe) ++keyframes;
    inliers.push_back(res.inliers);
    const Eigen::Isometry3d gt = rig.truth(t);  // ground truth in the first camera's frame
    const double err = (res.T_wc.translation() - gt.translation()).norm();
    worst = std::max(worst, err);
    last_err = err;
  }
  const double travelled = rig.route.at((frames - 1) / rig.c.camera.rate_hz).s;
  std::sort(inliers.begin(), inliers.end());
  std::printf("tracker: median inliers %d\n", inliers[inliers.size() / 2]);
  std::printf("tracker: %d/%d frames OK, %d keyframes, %zu map points, worst position error %.3f m, final %.3f m over %.1f m\n",
              ok, frames, keyframes, tracker.map().goodPoints(), worst, last_err, travelled);
  EXPECT_EQ(ok, frames);
  EXPECT_LT(last_err, 0.01 * travelled);  // under 1 % drift without any alignment
}

TEST(Tracker, GpsPriorBridgesAGapAndPicksRelocalisationCandidatesNearIt) {
  const SimRig rig;
  const auto voc = features::Vocabulary::load(std::string(ORBIS_SOURCE_DIR) + "/share/orbis/vocab/orbis_k10l4.voc");
  tracking::Tracker tracker(tracking::TrackingParams{}, rig.cam, rig.orb, &voc);
  long id = 0;
  for (; id < 30; ++id) ASSERT_TRUE(tracker.track(rig.frame(id, id * 0.1, id * 0.1)).has_pose);
  // 1.5 s of dropped frames: the motion model is invalid; the prior (here exact) seeds tracking.
  tracking::FramePrior prior;
  prior.T_cw = rig.truth(4.5).inverse();
  const auto bridged = tracker.track(rig.frame(id++, 4.5, 4.5), prior);
  ASSERT_TRUE(bridged.has_pose);
  EXPECT_TRUE(bridged.used_prior_pose);
  EXPECT_LT((bridged.T_wc.translation() - rig.truth(4.5).translation()).norm(), 0.3);
  // Kidnapped back to the start of the route: relocalisation tries the keyframes near the
  // prior's position first and succeeds on one of them.
  tracking::FramePrior near;
  near.centre = rig.truth(0.5).translation();
  near.radius_m = 5;
  const auto back = tracker.track(rig.frame(id++, 8.0, 0.5), near);  // a time gap: no motion model
  ASSERT_TRUE(back.has_pose);
  EXPECT_TRUE(back.relocalised);
  EXPECT_TRUE(back.prior_relocalisation);
  EXPECT_LT((back.T_wc.translation() - rig.truth(0.5).translation()).norm(), 0.3);
}

TEST(Tracker, PosesAndRelocalisationsFarFromThePriorPositionAreRefused) {
  const SimRig rig;
  const auto voc = features::Vocabulary::load(std::string(ORBIS_SOURCE_DIR) + "/share/orbis/vocab/orbis_k10l4.voc");
  // Full stereo weight for far matches: with this scene's seed the wrong candidates then reach
  // the relocalisation inlier bar, so that their refusal by the prior is what is tested (at
  // the default 0.25 they fall short of it and are not counted as refused).
  tracking::TrackingParams params;
  params.far_disparity_weight = 1.0;
  tracking::Tracker tracker(params, rig.cam, rig.orb, &voc);
  long id = 0;
  for (; id < 20; ++id) ASSERT_TRUE(tracker.track(rig.frame(id, id * 0.1, id * 0.1)).has_pose);
  // The GPS says the vehicle is 100 m away: the (correct) visual pose contradicts it, and so do
  // all the relocalisation candidates: the frame is not given a pose.
  const double t = id * 0.1;
  tracking::FramePrior wrong;
  wrong.centre = rig.truth(t).translation() + Eigen::Vector3d(100, 0, 0);
  wrong.radius_m = 15;
  const auto refused = tracker.track(rig.frame(id++, t, t), wrong);
  EXPECT_FALSE(refused.has_pose);
  EXPECT_TRUE(refused.prior_inconsistent);
  EXPECT_EQ(tracker.posesInconsistentWithPrior(), 1);
  EXPECT_GE(tracker.rejectedRelocalisations(), 1);
  // A prior that agrees with the images: tracking resumes (the reference keyframe, or a
  // relocalisation among the keyframes near the prior).
  const double t2 = id * 0.1;
  tracking::FramePrior right;
  right.centre = rig.truth(t2).translation() + Eigen::Vector3d(2, 1, 0);
  right.radius_m = 15;
  const auto resumed = tracker.track(rig.frame(id++, t2, t2), right);
  ASSERT_TRUE(resumed.has_pose);
  EXPECT_FALSE(resumed.prior_inconsistent);
  EXPECT_LT((resumed.T_wc.translation() - rig.truth(t2).translation()).norm(), 0.3);
}

TEST(Tracker, CorrectionsMoveTheMapAndTrackingContinuesInTheNewFrame) {
  const SimRig rig;
  tracking::Tracker tracker(tracking::TrackingParams{}, rig.cam, rig.orb);
  long id = 0;
  for (; id < 15; ++id) ASSERT_TRUE(tracker.track(rig.frame(id, id * 0.1, id * 0.1)).has_pose);
  map::Atlas& atlas = tracker.atlas();
  const int m = tracker.currentMapId();
  std::map<long, Eigen::Vector3d> centres, points;
  auto snapshot = [&] {
    centres.clear();
    points.clear();
    auto map = atlas.read(m);
    for (const auto& [k, kf] : map->keyframes()) centres[k] = kf.centre();
    for (const auto& [p, mp] : map->points()) points[p] = mp.position;
  };
  auto check = [&](const core::Sim3& S) {
    auto map = atlas.read(m);
    for (const auto& [k, kf] : map->keyframes()) EXPECT_LT((kf.centre() - S.apply(centres[k])).norm(), 1e-9) << k;
    for (const auto& [p, mp] : map->points())
      if (!mp.bad) {
        EXPECT_LT((mp.position - S.apply(points[p])).norm(), 1e-9) << p;
      }
  };
  // A whole-map rigid move (a stereo map's depth is metric: only its pose can change): a yaw of
  // 30 degrees and a shift. The next frames are tracked in the new frame: the tracker's last
  // frame and motion model followed the correction.
  const core::Sim3 S(1.0, Eigen::AngleAxisd(M_PI / 6, Eigen::Vector3d::UnitY()).toRotationMatrix(), {10, -3, 4});
  snapshot();
  const uint64_t before = atlas.read(m)->generation();
  ASSERT_TRUE(atlas.apply(map::PoseCorrection::wholeMap(m, before, S, "test")).applied);
  check(S);
  EXPECT_GT(atlas.read(m)->generation(), before);
  EXPECT_EQ(atlas.read(m)->corrections(), 1);
  for (; id < 25; ++id) {
    const double t = id * 0.1;
    const auto r = tracker.track(rig.frame(id, t, t));
    ASSERT_TRUE(r.has_pose) << id;
    EXPECT_EQ(r.map_corrections, 1);
    EXPECT_LT((r.T_wc.translation() - S.apply(rig.truth(t).translation())).norm(), 0.3) << id;
  }
  // A keyframe batch (what a loop closure sends) moving every keyframe 5 m up: the points follow
  // their reference keyframes, the last frame its reference keyframe.
  Eigen::Isometry3d up = Eigen::Isometry3d::Identity();
  up.translation() = Eigen::Vector3d(0, -5, 0);
  map::PoseCorrection batch;
  batch.map = m;
  {
    auto map = atlas.read(m);
    batch.base_generation = map->generation();
    for (const auto& [k, kf] : map->keyframes())
      if (!kf.bad) batch.keyframes[k] = {kf.T_cw, (up * kf.T_cw.inverse()).inverse(), 1.0};
  }
  snapshot();
  ASSERT_TRUE(atlas.apply(batch).applied);
  check(core::Sim3::fromIsometry(up));
  for (; id < 35; ++id) {
    const double t = id * 0.1;
    const auto r = tracker.track(rig.frame(id, t, t));
    ASSERT_TRUE(r.has_pose) << id;
    EXPECT_EQ(r.map_corrections, 2);
    EXPECT_LT((r.T_wc.translation() - up * S.apply(rig.truth(t).translation())).norm(), 0.3) << id;
  }
  // Stereo maps refuse a scale.
  EXPECT_THROW(atlas.apply(map::PoseCorrection::wholeMap(m, 0, core::Sim3(2.0, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()), "test")),
               core::Error);
}

TEST(Tracker, DeferredLocalBAGivesTheSameResultsEveryRunAndIsApplied) {
  // Sequential mode with local BA handed to the next frame (the default) against BA inside the
  // keyframe's frame: both track the car; the deferred one gives bit-identical poses run to run
  // (its solve's timing never reaches the map), and its BA results land in later frames.
  const SimRig rig;
  const int frames = 80;
  std::vector<tracking::Frame> input;
  for (int i = 0; i < frames; ++i) input.push_back(rig.frame(i, i / rig.c.camera.rate_hz, i / rig.c.camera.rate_hz));
  struct Run {
    std::vector<Eigen::Matrix4d> poses;
    int ok = 0, ba_in_keyframe_frames = 0, ba_in_other_frames = 0;
    double final_err = 0;
  };
  auto run = [&](int deferred_frames) {
    tracking::LocalMappingParams lm;
    lm.ba_deferred_frames = deferred_frames;
    tracking::Tracker tracker(tracking::TrackingParams{}, rig.cam, rig.orb, nullptr, lm);
    Run out;
    for (int i = 0; i < frames; ++i) {
      const auto res = tracker.track(input[static_cast<size_t>(i)]);
      out.poses.push_back(res.T_wc.matrix());
      if (res.state == tracking::TrackingState::Ok) ++out.ok;
      if (res.mapping.ba.keyframes > 0) ++(res.keyframe ? out.ba_in_keyframe_frames : out.ba_in_other_frames);
      out.final_err = (res.T_wc.translation() - rig.truth(i / rig.c.camera.rate_hz).translation()).norm();
    }
    tracker.finishMapping();
    return out;
  };
  const Run a = run(1), b = run(1), inline_ba = run(0);
  std::printf("deferred BA: %d/%d OK, BA applied in %d keyframe frames and %d others, final error %.3f m (inline: %.3f m)\n", a.ok,
              frames, a.ba_in_keyframe_frames, a.ba_in_other_frames, a.final_err, inline_ba.final_err);
  EXPECT_EQ(a.ok, frames);
  EXPECT_EQ(inline_ba.ok, frames);
  ASSERT_EQ(a.poses.size(), b.poses.size());
  for (size_t i = 0; i < a.poses.size(); ++i) ASSERT_EQ(a.poses[i], b.poses[i]) << "frame " << i;
  EXPECT_GT(a.ba_in_other_frames, 0);          // applied after the keyframe's frame...
  EXPECT_EQ(inline_ba.ba_in_other_frames, 0);  // ...where inline BA is always in it
  EXPECT_GT(inline_ba.ba_in_keyframe_frames, 0);
  const double travelled = rig.route.at((frames - 1) / rig.c.camera.rate_hz).s;
  EXPECT_LT(a.final_err, 0.01 * travelled);
  EXPECT_LT(a.final_err, inline_ba.final_err + 0.005 * travelled);
}

TEST(StereoFrame, TheRightImageOnTheHelperThreadGivesTheSameFrameAndItsErrorsReachTheCaller) {
  // The right image is extracted on the calling thread's helper (kept between frames): the same
  // features as extracting it here, frame after frame; a bad right image's error is thrown to
  // the caller, and the helper serves the next frame.
  const SimRig rig;
  for (long i = 0; i < 3; ++i) {
    const tracking::Frame f = rig.frame(i, i * 0.1, i * 0.1);
    const auto right = rig.orb.extract(f.right);
    features::StereoMatcher stereo{features::StereoParams{}, rig.orb};
    const auto left = rig.orb.extract(f.left);
    const auto matches = stereo.match(left, right, left.pyramid, right.pyramid, rig.cam.fx, rig.cam.baseline_m);
    ASSERT_EQ(f.size(), left.keypoints.size());
    size_t stereo_points = 0;
    for (size_t k = 0; k < f.size(); ++k) stereo_points += f.u_right[k] >= 0 ? 1 : 0;
    EXPECT_EQ(stereo_points, matches.size());
    for (const auto& m : matches) EXPECT_DOUBLE_EQ(f.u_right[static_cast<size_t>(m.left)], m.u_right);
  }
  const tracking::Frame good = rig.frame(5, 0.5, 0.5);
  cv::Mat colour;
  cv::cvtColor(good.right, colour, cv::COLOR_GRAY2BGR);
  EXPECT_THROW(tracking::makeStereoFrame(6, 0.6, good.left, colour, rig.cam, rig.orb, rig.stereo), core::InputError);
  cv::Mat colour_left;
  cv::cvtColor(good.left, colour_left, cv::COLOR_GRAY2BGR);
  EXPECT_THROW(tracking::makeStereoFrame(7, 0.7, colour_left, good.right, rig.cam, rig.orb, rig.stereo), core::InputError);
  const tracking::Frame again = tracking::makeStereoFrame(8, 0.8, good.left, good.right, rig.cam, rig.orb, rig.stereo);
  EXPECT_EQ(again.u_right, good.u_right);
}
