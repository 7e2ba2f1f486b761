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

}  // namespace orbis::tracking
