#include "orbis/tracking/Pnp.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace orbis::tracking {

PnpResult solvePnpRansac(const std::vector<Eigen::Vector3d>& world, const std::vector<cv::Point2f>& image,
                         const Camera& cam, int seed, double max_error_px, int iterations) {
  PnpResult r;
  if (world.size() < 4 || world.size() != image.size()) return r;
  std::vector<cv::Point3f> object;
  object.reserve(world.size());
  for (const auto& X : world) object.emplace_back(static_cast<float>(X.x()), static_cast<float>(X.y()), static_cast<float>(X.z()));
  const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  cv::Mat rvec, tvec;
  cv::theRNG().state = static_cast<uint64_t>(seed);  // OpenCV's RANSAC draws from the global RNG
  if (!cv::solvePnPRansac(object, image, K, cv::noArray(), rvec, tvec, false, iterations, static_cast<float>(max_error_px), 0.99,
                          r.inliers, cv::SOLVEPNP_EPNP))
    return r;
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Matrix3d Re;
  cv::cv2eigen(R, Re);
  r.T_cw.linear() = Re;
  r.T_cw.translation() = Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  r.ok = r.inliers.size() >= 4;
  return r;
}

bool poseFromAssociations(Frame& f, const Map& map, const Camera& cam, int seed, int min_inliers, double max_error_px,
                          int iterations) {
  std::vector<Eigen::Vector3d> object;
  std::vector<cv::Point2f> image;
  std::vector<size_t> index;
  for (size_t i = 0; i < f.size(); ++i) {
    const long pid = f.map_points[i];
    if (pid < 0) continue;
    object.push_back(map.point(pid).position);
    image.push_back(f.features.keypoints[i].pt);
    index.push_back(i);
  }
  const PnpResult pnp = solvePnpRansac(object, image, cam, seed, max_error_px, iterations);
  if (!pnp.ok || static_cast<int>(pnp.inliers.size()) < min_inliers) return false;
  std::vector<long> keep(f.size(), -1);
  for (int k : pnp.inliers) keep[index[static_cast<size_t>(k)]] = f.map_points[index[static_cast<size_t>(k)]];
  f.map_points = std::move(keep);
  f.T_cw = pnp.T_cw;
  return true;
}

}  // namespace orbis::tracking
