// Monocular tracking on a simulated nadir UAV survey with exact ground truth: two-view
// initialisation, scale from the GPS baseline, tracking with triangulated points only.
#include <gtest/gtest.h>

#include <algorithm>

#include "orbis/sim/Simulator.h"
#include "orbis/tracking/Tracker.h"

using namespace orbis;

namespace {
struct UavRig {
  sim::SimConfig c = [] {
    sim::SimConfig c;
    c.sim.scenario = "uav";
    c.sim.seed = 3;
    c.route.type = "lawnmower";
    c.route.altitude_m = 40;
    c.route.max_speed_m_s = 8;
    c.camera.stereo = false;
    c.camera.nadir = true;
    c.camera.width_px = 800;
    c.camera.height_px = 600;
    c.camera.fx_px = c.camera.fy_px = 600;
    c.camera.rate_hz = 2;
    c.camera.mount_x_m = 0;
    c.camera.mount_z_m = -0.1;
    return c;
  }();
  sim::World world = sim::buildWorld(c);
  sim::Route route = sim::buildRoute(c);
  sim::CameraModel cam_model = sim::cameraModel(c.camera);
  sim::Renderer renderer{world, cam_model};
  sim::Lighting light = sim::lighting(c.photometry);
  Eigen::Isometry3d T_bc = sim::cameraMount(c.camera);
  tracking::Camera cam{cam_model.fx, cam_model.fy, cam_model.cx, cam_model.cy, 0.0, cam_model.width, cam_model.height};
  features::OrbExtractor orb{features::OrbParams{}};

  tracking::Frame frame(long id, double t) const {
    sim::RenderResult R;
    renderer.render(route.at(t).pose() * T_bc, light, R);
    sim::Random rng = sim::Random::derived(1, 9, static_cast<uint64_t>(id));
    return tracking::makeMonoFrame(id, t, sim::exposeImage(R.radiance, 1.0, 1.0, 2.0, rng), cam, orb);
  }
  Eigen::Vector3d centre(double t) const { return (route.at(t).pose() * T_bc).translation(); }
};
}  // namespace

TEST(MonoTracker, InitialisesWithGpsScaleAndTracksANadirSurvey) {
  const UavRig rig;
  const auto voc = features::Vocabulary::load(std::string(ORBIS_SOURCE_DIR) + "/share/orbis/vocab/orbis_k10l4.voc");
  tracking::Tracker tracker(tracking::TrackingParams{}, rig.cam, rig.orb, &voc);
  const int frames = 40;  // 20 s at 2 Hz: the UAV accelerates along the first survey line
  std::vector<Eigen::Vector3d> est, truth;
  int ok = 0;
  for (int i = 0; i < frames; ++i) {
    const double t = 1.0 + i / rig.c.camera.rate_hz;
    tracking::FramePrior prior;
    prior.position_m = rig.centre(t);  // exact GPS: the scale is the true one
    const auto r = tracker.track(rig.frame(i, t), prior);
    if (!r.has_pose) continue;
    ++ok;
    est.push_back(r.T_wc.translation());
    truth.push_back(rig.centre(t));
  }
  ASSERT_EQ(tracker.initialisations().size(), 1u) << tracker.lastInitialisationFailure();
  const auto& init = tracker.initialisations().front();
  std::printf("mono: init %s at frame %ld-%ld (R_H %.2f, %d points, parallax %.1f deg), scale from %s (%.2f m), %d/%d frames tracked, %zu keyframes, %zu points\n",
              init.model.c_str(), init.frame1, init.frame2, init.ratio_h, init.points, init.parallax_deg, init.scale_from.c_str(),
              init.gps_baseline_m, ok, frames, tracker.map().keyframes().size(), tracker.map().goodPoints());
  EXPECT_EQ(init.scale_from, "gps");
  EXPECT_LE(init.frame2, 6);
  EXPECT_GE(ok, frames - 8);
  // Metric scale without any alignment: the travelled distance agrees with the truth.
  ASSERT_GE(est.size(), 10u);
  const double d_est = (est.back() - est.front()).norm(), d_true = (truth.back() - truth.front()).norm();
  std::printf("mono: travelled %.2f m estimated vs %.2f m true\n", d_est, d_true);
  EXPECT_NEAR(d_est / d_true, 1.0, 0.05);
}
