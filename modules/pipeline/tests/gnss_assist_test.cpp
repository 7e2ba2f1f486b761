// GPS assistance against an Atlas map whose keyframes lie on a known path: alignment, the prior
// pose, keyframe position priors through the constraint sink, and a monocular map moved into ENU
// by a whole-map correction.
#include <gtest/gtest.h>

#include <cmath>

#include "../src/GnssAssist.h"
#include "orbis/io/LocalFrame.h"
#include "orbis/map/Atlas.h"

using namespace orbis;

namespace {
const io::LocalEnuFrame kOrigin(48.0, 11.0, 500.0);

/** An L-shaped drive (40 m east, then 40 m north) at 5 m/s; camera z forward, y down. */
Eigen::Isometry3d truthEnu(double t) {
  const double s = 5.0 * t;
  Eigen::Vector3d p = s < 40 ? Eigen::Vector3d(s, 0, 1.5) : Eigen::Vector3d(40, s - 40, 1.5);
  const double heading = s < 40 ? 0.0 : M_PI / 2;  // direction of travel from east, counter-clockwise
  Eigen::Matrix3d R_enu_cam;  // camera z along travel, x to the right, y down
  const Eigen::Vector3d fwd(std::cos(heading), std::sin(heading), 0), right(std::sin(heading), -std::cos(heading), 0), down(0, 0, -1);
  R_enu_cam.col(0) = right;
  R_enu_cam.col(1) = down;
  R_enu_cam.col(2) = fwd;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R_enu_cam;
  T.translation() = p;
  return T;
}

io::GpsFix fixAt(double t, const Eigen::Vector3d& enu) {
  const Eigen::Vector3d llh = kOrigin.toGeodetic(enu);
  io::GpsFix f;
  f.time_s = t;
  f.latitude_deg = llh.x();
  f.longitude_deg = llh.y();
  f.altitude_m = llh.z();
  f.fix_quality = 4;
  f.hdop = 0.8;
  f.sigma_east_m = f.sigma_north_m = 0.05;
  f.sigma_up_m = 0.1;
  f.message = "BESTPOS";
  return f;
}

map::Frame frameAt(long id, double t, const Eigen::Isometry3d& T_wc) {
  map::Frame f;
  f.id = id;
  f.time_s = t;
  f.T_cw = T_wc.inverse();
  f.has_pose = true;
  return f;
}

struct Drive {
  gnss::GnssParams params;
  map::Atlas atlas;
  int map = atlas.createMap();
  map::KeyFramePriors sink{atlas};
  /** SLAM world = ENU moved by `slam_from_enu` (and scaled by `scale`, a monocular map). */
  core::Sim3 slam_from_enu;
  int seen = 0;
  explicit Drive(const core::Sim3& S, bool ba_priors) : slam_from_enu(S) {
    params.origin = "48 11 500";
    params.align_min_pairs = 8;
    params.align_every_keyframes = 2;
    params.prior_smoothing_s = 0;
    params.bundle_adjustment_prior = ba_priors ? "on" : "off";
  }
  Eigen::Isometry3d slamPose(double t) const { return slam_from_enu.applyToPose(truthEnu(t)); }
  /** Runs frames at 10 Hz for `seconds`, a keyframe every 5th; returns the assist's last prior. */
  tracking::FramePrior run(pipeline::GnssAssist& assist, double seconds) {
    tracking::FramePrior last;
    const Eigen::Vector3d antenna_vehicle(0, 0, 0);
    for (int k = 0; k <= static_cast<int>((seconds + 1) * 5); ++k) assist.addFix(fixAt(0.2 * k, truthEnu(0.2 * k).translation()), antenna_vehicle);
    for (int k = 0; 0.1 * k <= seconds; ++k) {
      const double t = 0.1 * k;
      last = assist.prior(t);
      tracking::TrackResult r;
      r.has_pose = true;
      r.state = tracking::TrackingState::Ok;
      r.T_wc = slamPose(t);
      r.keyframe = k % 5 == 0;
      if (r.keyframe) atlas.write(map)->addKeyFrame(frameAt(k, t, r.T_wc));
      assist.update(r, t, atlas, map);
      // Whole-map corrections (a monocular map moved into ENU): like the tracker, the next poses
      // are in the corrected world.
      auto m = atlas.read(map);
      for (; seen < m->corrections(); ++seen) slam_from_enu = m->worldChange(seen, -1) * slam_from_enu;
    }
    return last;
  }
};
}  // namespace

TEST(GnssAssist, AlignsAStereoMapAndPredictsTheNextPose) {
  const core::Sim3 S(1.0, Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix(), {3, -2, 0.5});
  Drive d(S, true);
  pipeline::GnssAssist assist(d.params, /*stereo=*/true, /*has_receiver=*/true);
  assist.setCamera(Eigen::Isometry3d::Identity(), Eigen::Matrix3d::Identity());
  assist.setConstraintSink(&d.sink);
  d.run(assist, 12.0);
  const gnss::Alignment a = assist.alignMap(*d.atlas.read(d.map));
  ASSERT_TRUE(a.valid) << a.status;
  EXPECT_LT(a.rmse_m, 0.01);
  // The alignment is the inverse of the SLAM frame's offset from ENU.
  const core::Sim3 enu_from_slam(a.scale, a.R, a.t);
  EXPECT_TRUE((enu_from_slam * S).isApprox(core::Sim3(), 1e-6)) << enu_from_slam * S;
  // The prior for a frame 0.1 s after the last: the GPS displacement from the last tracked pose.
  const tracking::FramePrior p = assist.prior(12.1);
  ASSERT_TRUE(p.T_cw && p.centre);
  EXPECT_LT((p.T_cw->inverse().translation() - d.slamPose(12.1).translation()).norm(), 0.02);
  EXPECT_LT((*p.centre - d.slamPose(12.1).translation()).norm(), 0.02);
  EXPECT_GE(p.radius_m, d.params.relocalisation_min_radius_m);
  // Stereo maps are never moved; keyframes got their position priors through the sink.
  auto map = d.atlas.read(d.map);
  EXPECT_EQ(map->corrections(), 0);
  int with_prior = 0;
  for (const auto& [id, kf] : map->keyframes()) {
    if (!kf.has_position_prior) continue;
    ++with_prior;
    EXPECT_LT((kf.prior_position - kf.centre()).norm(), 0.01) << id;
  }
  EXPECT_GT(with_prior, 10);
  EXPECT_EQ(assist.json()["keyframes_with_prior"].get<int>(), with_prior);
}

TEST(GnssAssist, MovesAMonocularMapIntoEnuThroughACorrection) {
  // A monocular map at a third of the metric scale, rotated and shifted.
  const core::Sim3 S(1.0 / 3.0, Eigen::AngleAxisd(-1.1, Eigen::Vector3d(0.1, 0.2, 1).normalized()).toRotationMatrix(), {1, 2, 3});
  Drive d(S, false);
  d.params.alignment = "similarity";
  pipeline::GnssAssist assist(d.params, /*stereo=*/false, /*has_receiver=*/true);
  assist.setCamera(Eigen::Isometry3d::Identity(), Eigen::Matrix3d::Identity());
  assist.setConstraintSink(&d.sink);
  std::vector<map::Event> corrections;
  d.atlas.subscribe([&](const map::Event& e) {
    if (e.kind == map::EventKind::PosesCorrected) corrections.push_back(e);
  });
  d.run(assist, 12.0);
  auto map = d.atlas.read(d.map);
  ASSERT_GE(map->corrections(), 1);
  ASSERT_FALSE(corrections.empty());
  EXPECT_EQ(corrections.front().source, "gnss");
  // The keyframes now sit at their ENU positions, at metric scale.
  for (const auto& [id, kf] : map->keyframes())
    EXPECT_LT((kf.centre() - truthEnu(kf.time_s).translation()).norm(), 0.05) << id;
  EXPECT_GE(assist.json()["map_transforms"].get<int>(), 1);
}

TEST(GnssAssist, NoReceiverNoAssistance) {
  Drive d(core::Sim3(), true);
  pipeline::GnssAssist assist(d.params, true, /*has_receiver=*/false);
  EXPECT_FALSE(assist.active());
  EXPECT_FALSE(assist.hasFixes());
  const tracking::FramePrior p = assist.prior(1.0);
  EXPECT_FALSE(p.T_cw || p.centre || p.position_m);
}
