#include "orbis/mapping/Cloud.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include <Eigen/Eigenvalues>

#include "orbis/core/Error.h"

namespace orbis::mapping {

void CloudParams::describe(core::ParamTable& t) {
  t.add("matcher", matcher, "dense stereo: sgbm (OpenCV StereoSGBM, semi-global) or bm (StereoBM, block matching: faster, sparser)").oneOf({"sgbm", "bm"});
  t.add("block_size", block_size, "matching window in pixels (odd; bm: at least 5)").range(1, 51);
  t.add("min_depth_m", min_depth_m, "nearer points are dropped; sets the disparity search range (baseline x fx / this)").min(0.05);
  t.add("max_depth_m", max_depth_m, "farther points are dropped (stereo depth noise grows with depth squared)").min(0.1);
  t.add("decimation", decimation, "downscale both images by this before matching (cost falls with its cube: size and disparity range)").range(1, 8);
  t.add("pixel_step", pixel_step, "take every n-th pixel of the disparity image in both directions").range(1, 32);
  t.add("colour", colour, "colour the points from the left image (grey when the log's images are grey)");
  t.add("voxel_m", voxel_m, "voxel-grid leaf for each keyframe's cloud and for the assembled cloud; 0: no downsampling").min(0);
  t.add("outlier_k", outlier_k, "statistical outlier removal: neighbours per point (PCL's default 50); 0: off").min(0);
  t.add("outlier_std", outlier_std, "... remove points whose mean neighbour distance exceeds the cloud's mean by this many standard deviations").min(0);
  t.add("ground_max_angle_deg", ground_max_angle_deg, "ground segmentation: surface normal within this angle of gravity's up").range(0, 90);
  t.add("ground_max_height_m", ground_max_height_m, "... and at most this high above the map's ground plane (the vehicle frame's z = 0)");
  t.add("normal_k", normal_k, "neighbours for each point's surface normal").min(3);
  t.add("neighbour_radius_m", neighbour_radius_m, "neighbour search radius for outlier removal and normals (farther points are not neighbours)").min(1e-3);
}

void CloudParams::checkConsistency(std::vector<std::string>& problems) const {
  if (block_size % 2 == 0) problems.push_back("[cloud] block_size must be odd (" + std::to_string(block_size) + ")");
  if (matcher == "bm" && block_size < 5) problems.push_back("[cloud] block_size must be at least 5 with matcher = bm");
  if (max_depth_m <= min_depth_m) problems.push_back("[cloud] max_depth_m must exceed min_depth_m");
}

void PointCloud::append(const PointCloud& o) {
  if (coloured() != o.coloured() && !empty() && !o.empty()) rgb.clear();  // mixed: drop colour
  const bool colour = (empty() ? o.coloured() : coloured()) && o.coloured();
  xyz.insert(xyz.end(), o.xyz.begin(), o.xyz.end());
  if (colour) rgb.insert(rgb.end(), o.rgb.begin(), o.rgb.end());
  else rgb.clear();
}

namespace {
cv::Mat grey(const cv::Mat& m) {
  if (m.channels() == 1) return m;
  cv::Mat g;
  cv::cvtColor(m, g, m.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return g;
}

struct VoxelKey {
  int64_t x, y, z;
  bool operator==(const VoxelKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct VoxelHash {
  size_t operator()(const VoxelKey& k) const {
    return static_cast<size_t>(k.x * 73856093LL) ^ static_cast<size_t>(k.y * 19349663LL) ^ static_cast<size_t>(k.z * 83492791LL);
  }
};
VoxelKey keyOf(const Eigen::Vector3f& p, double leaf) {
  return {static_cast<int64_t>(std::floor(p.x() / leaf)), static_cast<int64_t>(std::floor(p.y() / leaf)),
          static_cast<int64_t>(std::floor(p.z() / leaf))};
}
}  // namespace

PointCloud stereoCloud(const cv::Mat& left, const cv::Mat& right, const map::Camera& cam, const CloudParams& p) {
  PointCloud out;
  if (left.empty() || right.empty()) return out;
  if (left.size() != right.size())
    throw core::InputError("dense stereo: left and right images differ in size (" + std::to_string(left.cols) + "x" +
                           std::to_string(left.rows) + " vs " + std::to_string(right.cols) + "x" + std::to_string(right.rows) + ")");
  if (cam.monocular() || cam.fx <= 0) return out;
  cv::Mat gl = grey(left), gr = grey(right), colour_src = left;
  map::Camera c = cam;
  if (p.decimation > 1) {
    const cv::Size small(left.cols / p.decimation, left.rows / p.decimation);
    cv::resize(gl, gl, small, 0, 0, cv::INTER_AREA);
    cv::resize(gr, gr, small, 0, 0, cv::INTER_AREA);
    if (p.colour && left.channels() >= 3) cv::resize(left, colour_src, small, 0, 0, cv::INTER_AREA);
    const double d = p.decimation;
    // Pixel centres: u_small = (u + 0.5) / d - 0.5.
    c.fx /= d, c.fy /= d, c.cx = (c.cx + 0.5) / d - 0.5, c.cy = (c.cy + 0.5) / d - 0.5;
  }
  const double bf = c.bf();
  // Disparity range from the nearest depth wanted, in multiples of 16 (OpenCV's requirement).
  int num = static_cast<int>(std::ceil(bf / p.min_depth_m / 16.0)) * 16;
  num = std::clamp(num, 16, std::max(16, gl.cols / 16 * 16));
  // OpenCV's matchers leave the first `num` columns of the left image without disparities (their
  // match would lie left of the right image): pad both images on the left by `num` columns and crop
  // the result, so that the whole image is matched.
  cv::Mat pl, pr, padded;
  cv::copyMakeBorder(gl, pl, 0, 0, num, 0, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::copyMakeBorder(gr, pr, 0, 0, num, 0, cv::BORDER_CONSTANT, cv::Scalar(0));
  if (p.matcher == "bm") {
    auto bm = cv::StereoBM::create(num, p.block_size);
    bm->compute(pl, pr, padded);
  } else {
    const int cn = 1, b = p.block_size;
    auto sgbm = cv::StereoSGBM::create(0, num, b, 8 * cn * b * b, 32 * cn * b * b, 1, 63, 10, 100, 2, cv::StereoSGBM::MODE_SGBM);
    sgbm->compute(pl, pr, padded);
  }
  const cv::Mat disp16 = padded(cv::Rect(num, 0, gl.cols, gl.rows));
  const bool colour = p.colour;
  const bool bgr = colour_src.channels() >= 3;
  const double min_d = bf / p.max_depth_m;
  for (int v = 0; v < disp16.rows; v += p.pixel_step) {
    const int16_t* row = disp16.ptr<int16_t>(v);
    for (int u = 0; u < disp16.cols; u += p.pixel_step) {
      if (row[u] <= 0) continue;  // invalid (OpenCV marks them negative)
      const double d = row[u] / 16.0;
      if (d < min_d || u - d < 0) continue;  // the match would lie outside the right image (padding)
      const double z = bf / d;
      if (z < p.min_depth_m || z > p.max_depth_m) continue;
      out.xyz.emplace_back(static_cast<float>((u - c.cx) * z / c.fx), static_cast<float>((v - c.cy) * z / c.fy),
                           static_cast<float>(z));
      if (colour) {
        if (bgr) {
          const cv::Vec3b c = colour_src.channels() == 3 ? colour_src.at<cv::Vec3b>(v, u) : cv::Vec3b(colour_src.at<cv::Vec4b>(v, u)[0], colour_src.at<cv::Vec4b>(v, u)[1], colour_src.at<cv::Vec4b>(v, u)[2]);
          out.rgb.push_back({c[2], c[1], c[0]});
        } else {
          const uint8_t g = gl.at<uint8_t>(v, u);
          out.rgb.push_back({g, g, g});
        }
      }
    }
  }
  return out;
}

PointCloud voxelDownsample(const PointCloud& cloud, double leaf) {
  if (leaf <= 0 || cloud.empty()) return cloud;
  struct Acc {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
    int n = 0;
  };
  std::unordered_map<VoxelKey, size_t, VoxelHash> index;
  std::vector<Acc> acc;
  index.reserve(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) {
    auto [it, inserted] = index.emplace(keyOf(cloud.xyz[i], leaf), acc.size());
    if (inserted) acc.emplace_back();
    Acc& a = acc[it->second];
    a.sum += cloud.xyz[i].cast<double>();
    if (cloud.coloured()) a.rgb += Eigen::Vector3d(cloud.rgb[i][0], cloud.rgb[i][1], cloud.rgb[i][2]);
    ++a.n;
  }
  PointCloud out;
  out.xyz.reserve(acc.size());
  for (const Acc& a : acc) {
    out.xyz.push_back((a.sum / a.n).cast<float>());
    if (cloud.coloured()) {
      const Eigen::Vector3d c = a.rgb / a.n;
      out.rgb.push_back({static_cast<uint8_t>(std::lround(c.x())), static_cast<uint8_t>(std::lround(c.y())),
                         static_cast<uint8_t>(std::lround(c.z()))});
    }
  }
  return out;
}

std::vector<std::vector<int>> nearestNeighbours(const PointCloud& cloud, int k, double radius) {
  std::vector<std::vector<int>> out(cloud.size());
  if (cloud.empty() || k <= 0 || radius <= 0) return out;
  std::unordered_map<VoxelKey, std::vector<int>, VoxelHash> cells;
  cells.reserve(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) cells[keyOf(cloud.xyz[i], radius)].push_back(static_cast<int>(i));
  // Cell by cell: the 27 cells around a cell are looked up once for all of its points.
  std::vector<const std::vector<int>*> around;
  std::vector<std::pair<float, int>> cand;
  for (const auto& [c, members] : cells) {
    around.clear();
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = cells.find({c.x + dx, c.y + dy, c.z + dz});
          if (it != cells.end()) around.push_back(&it->second);
        }
    for (int i : members) {
      const Eigen::Vector3f& p = cloud.xyz[static_cast<size_t>(i)];
      cand.clear();
      for (const auto* cell : around)
        for (int j : *cell)
          if (j != i) cand.emplace_back((cloud.xyz[static_cast<size_t>(j)] - p).squaredNorm(), j);
      const size_t n = std::min(cand.size(), static_cast<size_t>(k));
      // The n smallest (distance, index) pairs in order: the same as a partial sort (pairs are
      // distinct), at a fraction of its cost over a few hundred candidates.
      if (n < cand.size()) std::nth_element(cand.begin(), cand.begin() + static_cast<long>(n), cand.end());
      std::sort(cand.begin(), cand.begin() + static_cast<long>(n));
      auto& o = out[static_cast<size_t>(i)];
      o.reserve(n);
      for (size_t m = 0; m < n; ++m) o.push_back(cand[m].second);
    }
  }
  return out;
}

PointCloud removeStatisticalOutliers(const PointCloud& cloud, int k, double std_mul, double radius) {
  if (k <= 0 || cloud.size() < 2) return cloud;
  const auto nn = nearestNeighbours(cloud, k, radius);
  std::vector<double> mean_d(cloud.size(), -1);
  double sum = 0, sum2 = 0;
  size_t n = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (nn[i].empty()) continue;
    double s = 0;
    for (int j : nn[i]) s += (cloud.xyz[static_cast<size_t>(j)] - cloud.xyz[i]).norm();
    // Missing neighbours (fewer than k within the search) count as at the search radius.
    s += radius * static_cast<double>(static_cast<size_t>(k) - nn[i].size());
    mean_d[i] = s / k;
    sum += mean_d[i], sum2 += mean_d[i] * mean_d[i], ++n;
  }
  PointCloud out;
  if (n == 0) return out;
  const double mu = sum / static_cast<double>(n);
  const double sd = std::sqrt(std::max(0.0, sum2 / static_cast<double>(n) - mu * mu));
  const double limit = mu + std_mul * sd;
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (mean_d[i] < 0 || mean_d[i] > limit) continue;
    out.xyz.push_back(cloud.xyz[i]);
    if (cloud.coloured()) out.rgb.push_back(cloud.rgb[i]);
  }
  return out;
}

std::vector<Eigen::Vector3f> estimateNormals(const PointCloud& cloud, const std::vector<std::vector<int>>& nn,
                                             const Eigen::Vector3f& viewpoint) {
  std::vector<Eigen::Vector3f> normals(cloud.size(), Eigen::Vector3f::Zero());
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (nn[i].size() < 3) continue;
    Eigen::Vector3d mean = cloud.xyz[i].cast<double>();
    for (int j : nn[i]) mean += cloud.xyz[static_cast<size_t>(j)].cast<double>();
    mean /= static_cast<double>(nn[i].size() + 1);
    Eigen::Matrix3d C = (cloud.xyz[i].cast<double>() - mean) * (cloud.xyz[i].cast<double>() - mean).transpose();
    for (int j : nn[i]) {
      const Eigen::Vector3d d = cloud.xyz[static_cast<size_t>(j)].cast<double>() - mean;
      C += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    Eigen::Vector3f nrm = es.eigenvectors().col(0).cast<float>();  // smallest eigenvalue
    if (nrm.dot(viewpoint - cloud.xyz[i]) < 0) nrm = -nrm;
    normals[i] = nrm.normalized();
  }
  return normals;
}

std::vector<bool> segmentGround(const PointCloud& cloud, const std::vector<Eigen::Vector3f>& normals, double max_angle_deg,
                                double max_height_m) {
  std::vector<bool> ground(cloud.size(), false);
  const double cos_max = std::cos(max_angle_deg * M_PI / 180);
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (normals[i].squaredNorm() < 0.5f) continue;
    ground[i] = std::abs(normals[i].z()) >= cos_max && cloud.xyz[i].z() <= max_height_m;
  }
  return ground;
}

}  // namespace orbis::mapping
