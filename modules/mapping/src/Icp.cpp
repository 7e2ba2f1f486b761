#include "orbis/mapping/Icp.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <nanoflann.hpp>

namespace orbis::mapping {

namespace {

struct CloudAdaptor {
  const std::vector<Eigen::Vector3f>& pts;
  size_t kdtree_get_point_count() const { return pts.size(); }
  float kdtree_get_pt(size_t i, size_t d) const { return pts[i][static_cast<Eigen::Index>(d)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>, CloudAdaptor, 3, uint32_t>;

double conditioning(const Eigen::Matrix3d& H) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(H);
  const double hi = es.eigenvalues().maxCoeff();
  return hi > 0 ? std::max(0.0, es.eigenvalues().minCoeff()) / hi : 0.0;
}

}  // namespace

IcpResult icpPointToPlane(const std::vector<Eigen::Vector3f>& given_source, const std::vector<Eigen::Vector3f>& given_target,
                          const Eigen::Isometry3d& initial, const IcpParams& p) {
  IcpResult out;
  // Non-finite points (no-return beams) are left out of both clouds.
  auto finite = [](const std::vector<Eigen::Vector3f>& in, std::vector<Eigen::Vector3f>& copy) -> const std::vector<Eigen::Vector3f>& {
    if (std::all_of(in.begin(), in.end(), [](const Eigen::Vector3f& x) { return x.allFinite(); })) return in;
    for (const auto& x : in)
      if (x.allFinite()) copy.push_back(x);
    return copy;
  };
  std::vector<Eigen::Vector3f> finite_source, finite_target;
  const std::vector<Eigen::Vector3f>& full_source = finite(given_source, finite_source);
  const std::vector<Eigen::Vector3f>& target = finite(given_target, finite_target);
  std::vector<Eigen::Vector3f> thinned;
  if (p.max_source_points > 0 && full_source.size() > p.max_source_points) {
    const double stride = static_cast<double>(full_source.size()) / static_cast<double>(p.max_source_points);
    for (size_t k = 0; k < p.max_source_points; ++k) thinned.push_back(full_source[static_cast<size_t>(k * stride)]);
  }
  const std::vector<Eigen::Vector3f>& source = thinned.empty() ? full_source : thinned;
  out.T_target_source = initial;
  if (source.size() < 6 || target.size() < 6) return out;
  // Target normals (PCA of the points within normal_radius_m); a point whose neighbourhood is not
  // a plane (a pole, an edge, a lone ring of a sparse scan) is not paired.
  std::vector<Eigen::Vector3f> normal(target.size(), Eigen::Vector3f::Zero());
  const CloudAdaptor adaptor{target};
  const KdTree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  {
    constexpr size_t kNormalK = 20;
    const float r2 = static_cast<float>(p.normal_radius_m * p.normal_radius_m);
    uint32_t idx[kNormalK];
    float d2[kNormalK];
    for (size_t i = 0; i < target.size(); ++i) {
      const size_t found = tree.knnSearch(target[i].data(), kNormalK, idx, d2);
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
      int n = 0;
      for (size_t k = 0; k < found; ++k) {
        if (d2[k] > r2) break;  // nearest first
        const Eigen::Vector3d d = target[idx[k]].cast<double>();
        mean += d;
        S += d * d.transpose();
        ++n;
      }
      if (n < p.normal_min_neighbours) continue;
      mean /= n;
      const Eigen::Matrix3d C = S / n - mean * mean.transpose();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
      const double sum = es.eigenvalues().sum();
      if (!(sum > 0) || es.eigenvalues()(0) > p.max_planarity * sum) continue;
      normal[i] = es.eigenvectors().col(0).cast<float>().normalized();
    }
  }
  // The nearest target point of x within `radius`, or -1.
  auto nearest = [&](const Eigen::Vector3f& x, double radius) {
    uint32_t i = 0;
    float d2 = 0;
    if (tree.knnSearch(x.data(), 1, &i, &d2) < 1 || d2 > radius * radius) return -1;
    return static_cast<int>(i);
  };
  const double start = std::max(p.max_correspondence_start_m, p.max_correspondence_end_m);
  const int iterations = std::max(1, p.max_iterations);
  // The pairing distance shrinks geometrically over the first half of the iterations.
  const int shrink = std::max(1, iterations / 2);
  const double ratio = std::pow(p.max_correspondence_end_m / start, 1.0 / shrink);
  Eigen::Isometry3d T = initial;
  for (int it = 0; it < iterations; ++it) {
    const double radius = it >= shrink ? p.max_correspondence_end_m : start * std::pow(ratio, it);
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    size_t pairs = 0;
    const Eigen::Matrix3f R = T.linear().cast<float>();
    const Eigen::Vector3f t = T.translation().cast<float>();
    for (const auto& s : source) {
      const Eigen::Vector3f x = R * s + t;
      const int j = nearest(x, radius);
      if (j < 0 || normal[static_cast<size_t>(j)].squaredNorm() < 0.5f) continue;
      const Eigen::Vector3d n = normal[static_cast<size_t>(j)].cast<double>();
      const Eigen::Vector3d xd = x.cast<double>();
      const double r = n.dot(xd - target[static_cast<size_t>(j)].cast<double>());
      Eigen::Matrix<double, 6, 1> J;
      J.head<3>() = xd.cross(n);  // d r / d omega for x -> exp(omega) x
      J.tail<3>() = n;
      const double w = std::abs(r) <= p.huber_m ? 1.0 : p.huber_m / std::abs(r);
      H += w * J * J.transpose();
      b += w * J * r;
      ++pairs;
    }
    if (pairs < 6) return out;
    const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
    if (ldlt.info() != Eigen::Success) return out;
    const Eigen::Matrix<double, 6, 1> dx = -ldlt.solve(b);
    if (!dx.allFinite()) return out;
    Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
    const double angle = dx.head<3>().norm();
    if (angle > 0) step.linear() = Eigen::AngleAxisd(angle, dx.head<3>() / angle).toRotationMatrix();
    step.translation() = dx.tail<3>();
    T = step * T;
    out.iterations = it + 1;
    if (it >= shrink && dx.tail<3>().norm() < p.converged_step_m && angle < 1e-5) break;
  }
  // The final pairs at the end distance: fit, inliers and the Hessian.
  const Eigen::Matrix3f R = T.linear().cast<float>();
  const Eigen::Vector3f t = T.translation().cast<float>();
  double sse = 0;
  for (const auto& s : source) {
    const Eigen::Vector3f x = R * s + t;
    const int j = nearest(x, p.max_correspondence_end_m);
    if (j < 0 || normal[static_cast<size_t>(j)].squaredNorm() < 0.5f) continue;
    const Eigen::Vector3d n = normal[static_cast<size_t>(j)].cast<double>();
    const Eigen::Vector3d xd = x.cast<double>();
    const double r = n.dot(xd - target[static_cast<size_t>(j)].cast<double>());
    Eigen::Matrix<double, 6, 1> J;
    J.head<3>() = xd.cross(n);
    J.tail<3>() = n;
    out.hessian += J * J.transpose();
    sse += r * r;
    ++out.pairs;
  }
  if (out.pairs < 6) return out;
  out.valid = true;
  out.T_target_source = T;
  out.inlier_fraction = static_cast<double>(out.pairs) / static_cast<double>(source.size());
  out.rmse_m = std::sqrt(sse / static_cast<double>(out.pairs));
  // Translation: the Schur complement of the rotation block (what the translation is worth once
  // the rotation is free too); rotation likewise.
  const Eigen::Matrix3d Hrr = out.hessian.topLeftCorner<3, 3>(), Htt = out.hessian.bottomRightCorner<3, 3>();
  const Eigen::Matrix3d Hrt = out.hessian.topRightCorner<3, 3>();
  const Eigen::FullPivLU<Eigen::Matrix3d> lr(Hrr), lt(Htt);
  out.translation_conditioning = lr.isInvertible() ? conditioning(Htt - Hrt.transpose() * lr.inverse() * Hrt) : 0.0;
  out.rotation_conditioning = lt.isInvertible() ? conditioning(Hrr - Hrt * lt.inverse() * Hrt.transpose()) : 0.0;
  return out;
}

}  // namespace orbis::mapping
