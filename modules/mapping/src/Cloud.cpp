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
  t.add("matcher", matcher, "dense stereo: sgbm (OpenCV StereoSGBM, semi-global, 5 paths), sgbm3 (its 3-way mode: faster, 3 paths) or bm (StereoBM, block matching: fastest, sparser)").oneOf({"sgbm", "sgbm3", "bm"});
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
  return stereoCloud(left, right, cam, p, 0.0);
}

PointCloud stereoCloud(const cv::Mat& left, const cv::Mat& right, const map::Camera& cam, const CloudParams& p,
                       double disparity_offset_px) {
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
    // MODE_SGBM_3WAY runs on OpenCV's threads in a fixed number of stripes (4, whatever the
    // number of threads), so its result is the same on every machine.
    auto sgbm = cv::StereoSGBM::create(0, num, b, 8 * cn * b * b, 32 * cn * b * b, 1, 63, 10, 100, 2,
                                       p.matcher == "sgbm3" ? cv::StereoSGBM::MODE_SGBM_3WAY : cv::StereoSGBM::MODE_SGBM);
    sgbm->compute(pl, pr, padded);
  }
  const cv::Mat disp16 = padded(cv::Rect(num, 0, gl.cols, gl.rows));
  const bool colour = p.colour;
  const bool bgr = colour_src.channels() >= 3;
  const double min_d = bf / p.max_depth_m;
  const double offset = disparity_offset_px / std::max(1, p.decimation);  // in the matched images' pixels
  for (int v = 0; v < disp16.rows; v += p.pixel_step) {
    const int16_t* row = disp16.ptr<int16_t>(v);
    for (int u = 0; u < disp16.cols; u += p.pixel_step) {
      if (row[u] <= 0) continue;  // invalid (OpenCV marks them negative)
      const double d = row[u] / 16.0 + offset;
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

namespace {
/** The points sorted by their cell of side `radius` (coordinates in structure-of-arrays form, so
 * that the distance loop vectorises), and each cell's range in that order. */
struct CellGrid {
  std::vector<int> index;  // original point index, cell by cell
  std::vector<float> x, y, z;
  std::vector<VoxelKey> keys;                // one per cell, in the order of their first points
  std::vector<std::pair<int, int>> ranges;   // [begin, end) of each cell in `index`
  std::unordered_map<VoxelKey, int, VoxelHash> cell_of;
};

CellGrid makeGrid(const PointCloud& cloud, double radius) {
  CellGrid g;
  const size_t n = cloud.size();
  std::vector<int> cell(n);
  g.cell_of.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    auto [it, inserted] = g.cell_of.emplace(keyOf(cloud.xyz[i], radius), static_cast<int>(g.keys.size()));
    if (inserted) g.keys.push_back(it->first);
    cell[i] = it->second;
  }
  std::vector<int> start(g.keys.size() + 1, 0);
  for (int c : cell) ++start[static_cast<size_t>(c) + 1];
  for (size_t c = 0; c < g.keys.size(); ++c) start[c + 1] += start[c];
  g.ranges.resize(g.keys.size());
  for (size_t c = 0; c < g.keys.size(); ++c) g.ranges[c] = {start[c], start[c]};
  g.index.resize(n), g.x.resize(n), g.y.resize(n), g.z.resize(n);
  for (size_t i = 0; i < n; ++i) {  // ascending original index within each cell
    const int at = g.ranges[static_cast<size_t>(cell[i])].second++;
    g.index[static_cast<size_t>(at)] = static_cast<int>(i);
    g.x[static_cast<size_t>(at)] = cloud.xyz[i].x(), g.y[static_cast<size_t>(at)] = cloud.xyz[i].y(), g.z[static_cast<size_t>(at)] = cloud.xyz[i].z();
  }
  return g;
}

/** Neighbour lists in one block: point i's are entries [offset[i], offset[i + 1]), nearest first
 * (ties by index), with their squared distances. */
struct NeighbourLists {
  std::vector<size_t> offset;
  std::vector<int> index;
  std::vector<float> d2;
  size_t size(size_t i) const { return offset[i + 1] - offset[i]; }
};

/** The k nearest neighbours within `radius` of every point, never the point itself. */
NeighbourLists neighbourLists(const PointCloud& cloud, int k, double radius) {
  NeighbourLists out;
  const size_t n = cloud.size();
  out.offset.assign(n + 1, 0);
  if (n == 0 || k <= 0 || radius <= 0) return out;
  const CellGrid g = makeGrid(cloud, radius);
  const float r2 = static_cast<float>(radius * radius);
  // Per point: its list, stored at its own slot of at most k entries, then compacted.
  const size_t kk = static_cast<size_t>(k);
  std::vector<int> count(n, 0);
  std::vector<int> idx(n * kk);
  std::vector<float> dist(n * kk);
  std::vector<std::pair<int, int>> around;
  std::vector<float> d;
  std::vector<std::pair<float, int>> cand;
  for (size_t c = 0; c < g.keys.size(); ++c) {
    // The 27 cells around this one, looked up once for all of its points.
    around.clear();
    const VoxelKey& key = g.keys[c];
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = g.cell_of.find({key.x + dx, key.y + dy, key.z + dz});
          if (it != g.cell_of.end()) around.push_back(g.ranges[static_cast<size_t>(it->second)]);
        }
    for (int a = g.ranges[c].first; a < g.ranges[c].second; ++a) {
      const float px = g.x[static_cast<size_t>(a)], py = g.y[static_cast<size_t>(a)], pz = g.z[static_cast<size_t>(a)];
      cand.clear();
      for (const auto& [b, e] : around) {
        d.resize(static_cast<size_t>(e - b));
        const float* X = g.x.data() + b;
        const float* Y = g.y.data() + b;
        const float* Z = g.z.data() + b;
        for (int m = 0; m < e - b; ++m) {
          const float dx = X[m] - px, dy = Y[m] - py, dz = Z[m] - pz;
          d[static_cast<size_t>(m)] = dx * dx + dy * dy + dz * dz;
        }
        for (int m = 0; m < e - b; ++m)
          if (d[static_cast<size_t>(m)] <= r2 && b + m != a) cand.emplace_back(d[static_cast<size_t>(m)], g.index[static_cast<size_t>(b + m)]);
      }
      const size_t take = std::min(cand.size(), kk);
      // The `take` smallest (distance, index) pairs in order: the same as a partial sort (pairs are
      // distinct), at a fraction of its cost.
      if (take < cand.size()) std::nth_element(cand.begin(), cand.begin() + static_cast<long>(take), cand.end());
      std::sort(cand.begin(), cand.begin() + static_cast<long>(take));
      const size_t i = static_cast<size_t>(g.index[static_cast<size_t>(a)]);
      count[i] = static_cast<int>(take);
      for (size_t m = 0; m < take; ++m) idx[i * kk + m] = cand[m].second, dist[i * kk + m] = cand[m].first;
    }
  }
  for (size_t i = 0; i < n; ++i) out.offset[i + 1] = out.offset[i] + static_cast<size_t>(count[i]);
  out.index.resize(out.offset[n]);
  out.d2.resize(out.offset[n]);
  for (size_t i = 0; i < n; ++i) {
    std::copy_n(idx.begin() + static_cast<long>(i * kk), count[i], out.index.begin() + static_cast<long>(out.offset[i]));
    std::copy_n(dist.begin() + static_cast<long>(i * kk), count[i], out.d2.begin() + static_cast<long>(out.offset[i]));
  }
  return out;
}

/** Statistical outlier removal on neighbour lists: which points to keep. */
std::vector<bool> inlierMask(const PointCloud& cloud, const NeighbourLists& nn, int k, double std_mul, double radius) {
  std::vector<double> mean_d(cloud.size(), -1);
  double sum = 0, sum2 = 0;
  size_t n = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (nn.size(i) == 0) continue;
    double s = 0;
    for (size_t m = nn.offset[i]; m < nn.offset[i + 1]; ++m) s += std::sqrt(static_cast<double>(nn.d2[m]));
    // Missing neighbours (fewer than k within the search radius) count as at the radius.
    s += radius * static_cast<double>(static_cast<size_t>(k) - nn.size(i));
    mean_d[i] = s / k;
    sum += mean_d[i], sum2 += mean_d[i] * mean_d[i], ++n;
  }
  std::vector<bool> keep(cloud.size(), false);
  if (n == 0) return keep;
  const double mu = sum / static_cast<double>(n);
  const double sd = std::sqrt(std::max(0.0, sum2 / static_cast<double>(n) - mu * mu));
  const double limit = mu + std_mul * sd;
  for (size_t i = 0; i < cloud.size(); ++i) keep[i] = mean_d[i] >= 0 && mean_d[i] <= limit;
  return keep;
}

PointCloud subset(const PointCloud& cloud, const std::vector<bool>& keep) {
  PointCloud out;
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (!keep[i]) continue;
    out.xyz.push_back(cloud.xyz[i]);
    if (cloud.coloured()) out.rgb.push_back(cloud.rgb[i]);
  }
  return out;
}
}  // namespace

std::vector<std::vector<int>> nearestNeighbours(const PointCloud& cloud, int k, double radius) {
  const NeighbourLists nn = neighbourLists(cloud, k, radius);
  std::vector<std::vector<int>> out(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) out[i].assign(nn.index.begin() + static_cast<long>(nn.offset[i]), nn.index.begin() + static_cast<long>(nn.offset[i + 1]));
  return out;
}

PointCloud removeStatisticalOutliers(const PointCloud& cloud, int k, double std_mul, double radius) {
  if (k <= 0 || cloud.size() < 2) return cloud;
  return subset(cloud, inlierMask(cloud, neighbourLists(cloud, k, radius), k, std_mul, radius));
}

FilteredCloud filterWithNormals(const PointCloud& cloud, int outlier_k, double std_mul, int normal_k, double radius,
                                const Eigen::Vector3f& viewpoint) {
  FilteredCloud out;
  if (outlier_k <= 0 || cloud.size() < 2 || normal_k > outlier_k) {
    // Nothing to share: the two searches apart.
    out.cloud = removeStatisticalOutliers(cloud, outlier_k, std_mul, radius);
    out.normals = estimateNormals(out.cloud, nearestNeighbours(out.cloud, normal_k, radius), viewpoint);
    return out;
  }
  const NeighbourLists nn = neighbourLists(cloud, outlier_k, radius);
  const std::vector<bool> keep = inlierMask(cloud, nn, outlier_k, std_mul, radius);
  std::vector<int> renumber(cloud.size(), -1);
  int kept = 0;
  for (size_t i = 0; i < cloud.size(); ++i)
    if (keep[i]) renumber[i] = kept++;
  out.cloud = subset(cloud, keep);
  // A kept point's nearest kept neighbours, in order, are the kept ones of its outlier list (the
  // new numbering keeps the old order, so ties fall the same way). That list is the whole answer
  // when it holds normal_k kept points, or when it was not cut at outlier_k (every point within
  // the radius is in it); otherwise the filtered cloud is searched again for that point.
  std::vector<std::vector<int>> normal_nn(out.cloud.size());
  std::vector<size_t> again;
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (!keep[i]) continue;
    auto& o = normal_nn[static_cast<size_t>(renumber[i])];
    o.reserve(static_cast<size_t>(normal_k));
    for (size_t m = nn.offset[i]; m < nn.offset[i + 1] && static_cast<int>(o.size()) < normal_k; ++m)
      if (keep[static_cast<size_t>(nn.index[m])]) o.push_back(renumber[static_cast<size_t>(nn.index[m])]);
    if (static_cast<int>(o.size()) < normal_k && static_cast<int>(nn.size(i)) == outlier_k) again.push_back(static_cast<size_t>(renumber[i]));
  }
  if (!again.empty()) {
    const auto full = nearestNeighbours(out.cloud, normal_k, radius);
    for (size_t i : again) normal_nn[i] = full[i];
  }
  out.normals = estimateNormals(out.cloud, normal_nn, viewpoint);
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
