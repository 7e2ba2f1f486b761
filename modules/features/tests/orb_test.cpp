// ORB extraction and stereo matching on simulated images with exact ground truth.
#include <gtest/gtest.h>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <iomanip>

#include "orbis/core/SplitMix.h"
#include "orbis/features/OrbExtractor.h"
#include "orbis/features/StereoMatcher.h"
#include "orbis/sim/Simulator.h"

using namespace orbis;

namespace {
struct StereoFrame {
  cv::Mat left, right, depth;
  double fx, baseline;
};

StereoFrame renderPair(double t, int width = 1226, int height = 370, double fx = 707) {
  sim::SimConfig c;
  c.camera.width_px = width;
  c.camera.height_px = height;
  c.camera.fx_px = c.camera.fy_px = fx;
  c.camera.baseline_m = 0.54;
  static const sim::World world = sim::buildWorld(c);
  const sim::Route route = sim::buildRoute(c);
  const sim::Renderer renderer(world, sim::cameraModel(c.camera));
  const auto light = sim::lighting(c.photometry);
  const Eigen::Isometry3d T_wl = route.at(t).pose() * sim::cameraMount(c.camera);
  Eigen::Isometry3d T_lr = Eigen::Isometry3d::Identity();
  T_lr.translation().x() = c.camera.baseline_m;
  sim::RenderResult L, R;
  renderer.render(T_wl, light, L);
  renderer.render(T_wl * T_lr, light, R);
  sim::Random rng(3);
  return {sim::exposeImage(L.radiance, 1.0, 1.0, 2.0, rng), sim::exposeImage(R.radiance, 1.0, 1.0, 2.0, rng), L.depth, fx,
          c.camera.baseline_m};
}
}  // namespace

TEST(Orb, DeterministicAndAsManyAsAsked) {
  const auto f = renderPair(12.0);
  features::OrbParams p;
  features::OrbExtractor orb(p);
  const auto a = orb.extract(f.left), b = orb.extract(f.left);
  ASSERT_EQ(a.keypoints.size(), b.keypoints.size());
  for (size_t i = 0; i < a.keypoints.size(); ++i) {
    EXPECT_EQ(a.keypoints[i].pt, b.keypoints[i].pt);
    EXPECT_EQ(a.keypoints[i].angle, b.keypoints[i].angle);
  }
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_HAMMING), 0);
  EXPECT_GT(a.keypoints.size(), 0.8 * p.features);
  EXPECT_LE(a.keypoints.size(), static_cast<size_t>(p.features));
  // Every level contributes, about as the geometric series says.
  std::vector<int> per(p.levels, 0);
  for (const auto& k : a.keypoints) per[k.octave]++;
  for (int l = 0; l < p.levels; ++l) EXPECT_GT(per[l], 0.4 * orb.featuresPerLevel()[l]) << "level " << l;
}

TEST(Orb, OctreeSpreadsKeypointsOverTheImage) {
  const auto f = renderPair(12.0);
  features::OrbParams p;
  p.features = 1000;
  features::OrbExtractor orb(p);
  const auto a = orb.extract(f.left);
  // Occupancy of a 8x4 grid by level-0 keypoints vs the same number of strongest plain FAST corners.
  auto occupied = [&](const std::vector<cv::Point2f>& pts) {
    std::vector<int> cells(32, 0);
    for (const auto& q : pts) cells[std::min(3, static_cast<int>(q.y * 4 / f.left.rows)) * 8 + std::min(7, static_cast<int>(q.x * 8 / f.left.cols))]++;
    return static_cast<int>(std::count_if(cells.begin(), cells.end(), [](int n) { return n > 0; }));
  };
  std::vector<cv::Point2f> orb_pts;
  for (const auto& k : a.keypoints)
    if (k.octave == 0) orb_pts.push_back(k.pt);
  std::vector<cv::KeyPoint> fast;
  cv::FAST(f.left, fast, 20, true);
  std::sort(fast.begin(), fast.end(), [](const auto& x, const auto& y) { return x.response > y.response; });
  fast.resize(std::min(fast.size(), orb_pts.size()));
  std::vector<cv::Point2f> fast_pts;
  for (const auto& k : fast) fast_pts.push_back(k.pt);
  const int o = occupied(orb_pts), q = occupied(fast_pts);
  std::printf("occupied cells of 32: octree ORB %d, strongest FAST %d (%zu points each)\n", o, q, orb_pts.size());
  EXPECT_GE(o, q);
  EXPECT_GE(o, 24);  // everything but the sky
}

TEST(Orb, DescriptorsAreRotationInvariant) {
  const auto f = renderPair(12.0, 640, 480, 500);
  features::OrbExtractor orb(features::OrbParams{});
  const auto a = orb.extract(f.left);
  // Rotate the image by 30 degrees about its centre and find the same keypoints again.
  const cv::Point2f centre(f.left.cols / 2.0f, f.left.rows / 2.0f);
  const cv::Mat R = cv::getRotationMatrix2D(centre, 30, 1.0);
  cv::Mat rotated;
  cv::warpAffine(f.left, rotated, R, f.left.size(), cv::INTER_LINEAR);
  const auto b = orb.extract(rotated);
  int pairs = 0, good = 0;
  for (size_t i = 0; i < a.keypoints.size(); ++i) {
    const auto& k = a.keypoints[i];
    if (k.octave != 0) continue;
    const cv::Point2f p(static_cast<float>(R.at<double>(0, 0) * k.pt.x + R.at<double>(0, 1) * k.pt.y + R.at<double>(0, 2)),
                        static_cast<float>(R.at<double>(1, 0) * k.pt.x + R.at<double>(1, 1) * k.pt.y + R.at<double>(1, 2)));
    for (size_t j = 0; j < b.keypoints.size(); ++j) {
      if (b.keypoints[j].octave != 0 || cv::norm(b.keypoints[j].pt - p) > 1.0) continue;
      ++pairs;
      if (features::descriptorDistance(a.descriptors.row(static_cast<int>(i)), b.descriptors.row(static_cast<int>(j))) < 50) ++good;
      break;
    }
  }
  std::printf("rotation by 30 deg: %d re-detected keypoints, %d with descriptor distance < 50\n", pairs, good);
  ASSERT_GT(pairs, 50);
  EXPECT_GT(static_cast<double>(good) / pairs, 0.6);
}

TEST(Stereo, SubPixelDisparitiesMatchGroundTruth) {
  const auto f = renderPair(12.0);
  features::OrbExtractor orb(features::OrbParams{});
  features::StereoMatcher matcher(features::StereoParams{}, orb);
  const auto L = orb.extract(f.left), R = orb.extract(f.right);
  const auto matches = matcher.match(L, R, orb.pyramid(f.left), orb.pyramid(f.right), f.fx, f.baseline);
  std::vector<double> err;
  std::vector<std::vector<double>> by_octave(8);
  size_t close = 0;
  for (const auto& m : matches) {
    const auto& k = L.keypoints[static_cast<size_t>(m.left)];
    const int u = static_cast<int>(std::lround(k.pt.x)), v = static_cast<int>(std::lround(k.pt.y));
    const cv::Mat patch = f.depth(cv::Rect(std::max(0, u - 2), std::max(0, v - 2), 5, 5));
    double mn, mx;
    cv::minMaxLoc(patch, &mn, &mx);
    if (!std::isfinite(mx) || mx > 1.03 * mn) continue;  // depth edge
    // The depth plane is locally smooth: interpolate at the sub-pixel keypoint.
    cv::Mat z;
    cv::getRectSubPix(f.depth, cv::Size(1, 1), k.pt, z, CV_32F);
    err.push_back(std::abs(m.disparity_px - f.fx * f.baseline / z.at<float>(0, 0)));
    by_octave[static_cast<size_t>(k.octave)].push_back(err.back());
    if (m.close) ++close;
  }
  for (size_t o = 0; o < by_octave.size(); ++o) {
    auto& e = by_octave[o];
    if (e.empty()) continue;
    std::sort(e.begin(), e.end());
    std::printf("  octave %zu: %zu matches, median %.3f px\n", o, e.size(), e[e.size() / 2]);
  }
  ASSERT_GT(err.size(), 400u);
  std::sort(err.begin(), err.end());
  const double median = err[err.size() / 2], p90 = err[err.size() * 9 / 10];
  std::printf("stereo: %zu matches (%zu away from depth edges, %zu close), |disparity error| median %.3f px, p90 %.3f px\n",
              matches.size(), err.size(), close, median, p90);
  // Measured: median 0.35 px over all octaves (0.25 px at octave 0, growing with the level's
  // scale), p90 0.97 px.
  EXPECT_LT(median, 0.45);
  EXPECT_LT(p90, 1.3);
  EXPECT_LT(by_octave[0][by_octave[0].size() / 2], 0.35);
}

TEST(Orb, RoundHalfAwayIsLround) {
  // Exact ties, values next to them, negatives, large values and a random sweep.
  std::vector<double> xs = {0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 0.49999999999999994, -0.49999999999999994,
                            12.5, -12.5, 1e15 + 0.5, -1e15 - 0.5, 13.0, -13.0};
  for (double x : {0.5, 1.5, 7.5, -3.5}) xs.push_back(std::nextafter(x, 0.0)), xs.push_back(std::nextafter(x, 100.0));
  uint64_t state = 7;
  for (int i = 0; i < 200000; ++i) xs.push_back(40.0 * (orbis::core::splitMixUniform(state) - 0.5));
  for (double x : xs) ASSERT_EQ(orbis::features::roundHalfAway(x), std::lround(x)) << std::setprecision(20) << x;
}
