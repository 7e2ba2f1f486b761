// Rendered geometry against projection: checkerboard corners found in the image land where the
// ground-truth pose projects them.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdlib>
#include <opencv2/imgcodecs.hpp>

#include "orbis/sim/Renderer.h"

using namespace orbis::sim;

namespace {
/** A 1 m checkerboard (8x8 squares of 0.125 m... scaled) standing upright 4 m in front. */
World boardWorld(double square_m) {
  World w;
  const int board = w.addTexture(makeCheckerboard(8, square_m, 64));
  Quad q;
  q.origin = {-4 * square_m, 4.0, 2.0 - 4 * square_m};  // in the x-z plane at y = 4 (ENU: north)
  q.u = {8 * square_m, 0, 0};
  q.v = {0, 0, 8 * square_m};
  q.texture = board;
  w.quads.push_back(q);
  // A white backdrop just behind the board gives the detector its quiet zone.
  Texture white = makeTexture(TextureKind::Flat, 1, 16, 1);
  for (auto& l : white.levels) l.setTo(1.0);
  Quad back;
  back.origin = {-1.5, 4.05, 0.5};
  back.u = {3, 0, 0};
  back.v = {0, 0, 3};
  back.texture = w.addTexture(white);
  w.quads.push_back(back);
  return w;
}

/** Camera looking north (+y) from (0, 0, 2), x right = east, y down. */
Eigen::Isometry3d lookingNorth(double yaw_deg, double x_offset) {
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d(1, 0, 0);   // camera x -> east
  R.col(1) = Eigen::Vector3d(0, 0, -1);  // camera y -> down
  R.col(2) = Eigen::Vector3d(0, 1, 0);   // camera z -> north
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()) * R;
  T.translation() = Eigen::Vector3d(x_offset, 0, 2.0);
  return T;
}

double maxCornerError(const CameraModel& cam, const Eigen::Isometry3d& T_wc, double square_m) {
  const World w = boardWorld(square_m);
  Renderer r(w, cam);
  RenderResult out;
  Lighting flat;
  flat.ambient = 1.0;
  r.render(T_wc, flat, out);
  cv::Mat img;
  out.radiance.convertTo(img, CV_8U, 255.0);
  if (const char* dump = std::getenv("ORBIS_DUMP_RENDER")) cv::imwrite(dump, img);
  std::vector<cv::Point2f> found;
  const bool ok = cv::findChessboardCorners(img, cv::Size(7, 7), found,
                                            cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
  EXPECT_TRUE(ok);
  if (!ok) return 1e9;
  cv::cornerSubPix(img, found, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
  // Inner corners of the board in the world, projected with the ground-truth pose.
  const Eigen::Isometry3d T_cw = T_wc.inverse();
  double worst = 0;
  for (int i = 1; i <= 7; ++i)
    for (int j = 1; j <= 7; ++j) {
      const Eigen::Vector3d p = T_cw * Eigen::Vector3d(-4 * square_m + i * square_m, 4.0, 2.0 - 4 * square_m + j * square_m);
      const Eigen::Vector2d px = cam.project(p);
      double best = 1e9;
      for (const auto& f : found) best = std::min(best, std::hypot(f.x - px.x(), f.y - px.y()));
      worst = std::max(worst, best);
    }
  std::printf("max corner error %.3f px over 49 corners\n", worst);
  return worst;
}
}  // namespace

TEST(Renderer, CornersProjectWithinHalfAPixel) {
  CameraModel cam;
  EXPECT_LT(maxCornerError(cam, lookingNorth(0, 0), 0.15), 0.5);
  EXPECT_LT(maxCornerError(cam, lookingNorth(12, 0.3), 0.15), 0.5);  // oblique view
}

TEST(Renderer, CornersProjectWithinHalfAPixelWithDistortion) {
  CameraModel cam;
  cam.k1 = -0.28;
  cam.k2 = 0.07;
  cam.p1 = 2e-4;
  cam.p2 = 2e-5;
  EXPECT_LT(maxCornerError(cam, lookingNorth(8, -0.2), 0.15), 0.5);
}

TEST(Renderer, DepthIsTrueZAndOcclusionWorks) {
  World w = boardWorld(0.15);
  // A second board closer to the camera covering part of the first.
  Quad front = w.quads[0];
  front.origin.y() = 2.0;
  front.origin.x() -= 0.5;
  w.quads.push_back(front);
  CameraModel cam;
  Renderer r(w, cam);
  RenderResult out;
  r.render(lookingNorth(0, 0), Lighting{}, out);
  // The optical axis hits the near board (y = 2) first: depth 2 m exactly.
  EXPECT_NEAR(out.depth.at<float>(240, 320), 2.0, 1e-5);
  // Right of the near board: the far board (x < 0.6 m at 4 m), then the backdrop at 4.05 m.
  EXPECT_NEAR(out.depth.at<float>(240, 360), 4.0, 1e-4);
  EXPECT_NEAR(out.depth.at<float>(240, 400), 4.05, 1e-4);
  EXPECT_TRUE(std::isinf(out.depth.at<float>(5, 5)));  // sky
}
