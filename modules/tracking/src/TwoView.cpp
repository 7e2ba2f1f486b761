#include "orbis/tracking/TwoView.h"

#include "orbis/core/Sim3.h"

#include "MatchGeometry.h"

#include <opencv2/calib3d.hpp>

#include <Eigen/SVD>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "orbis/core/Log.h"
#include "orbis/core/SplitMix.h"

namespace orbis::tracking {

namespace {
constexpr double kCosNoParallax = 0.99998;  // ORB-SLAM: rays closer than this give no depth

/** Hartley normalisation: zero mean, unit mean absolute deviation per axis (as ORB-SLAM). */
Eigen::Matrix3d normaliser(const std::vector<Eigen::Vector2d>& p) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& x : p) mean += x;
  mean /= static_cast<double>(p.size());
  Eigen::Vector2d dev = Eigen::Vector2d::Zero();
  for (const auto& x : p) dev += (x - mean).cwiseAbs();
  dev /= static_cast<double>(p.size());
  const double sx = dev.x() > 1e-12 ? 1.0 / dev.x() : 1.0, sy = dev.y() > 1e-12 ? 1.0 / dev.y() : 1.0;
  Eigen::Matrix3d T;
  T << sx, 0, -mean.x() * sx, 0, sy, -mean.y() * sy, 0, 0, 1;
  return T;
}

std::vector<Eigen::Vector2d> transformPoints(const Eigen::Matrix3d& T, const std::vector<Eigen::Vector2d>& p) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(p.size());
  for (const auto& x : p) out.push_back((T * x.homogeneous()).hnormalized());
  return out;
}

struct MotionCheck {
  int good = 0;
  double parallax_deg = 0;
  std::vector<Eigen::Vector3d> points;
  std::vector<bool> triangulated;
};

/** ORB-SLAM's CheckRT: triangulates the inliers under motion (R, t) and counts the points in
 * front of both cameras with a small reprojection error. */
MotionCheck checkMotion(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const std::vector<Eigen::Vector2d>& p1,
                        const std::vector<Eigen::Vector2d>& p2, const std::vector<bool>& inlier, const Eigen::Matrix3d& K,
                        double sigma_px) {
  MotionCheck c;
  c.points.assign(p1.size(), Eigen::Vector3d::Zero());
  c.triangulated.assign(p1.size(), false);
  Eigen::Matrix<double, 3, 4> P1 = Eigen::Matrix<double, 3, 4>::Zero(), P2;
  P1.leftCols<3>() = K;
  P2.leftCols<3>() = K * R;
  P2.col(3) = K * t;
  const Eigen::Vector3d O2 = -R.transpose() * t;
  const double th2 = 4.0 * sigma_px * sigma_px;
  std::vector<double> cos_parallax;
  for (size_t i = 0; i < p1.size(); ++i) {
    if (!inlier[i]) continue;
    const Eigen::Vector3d X = triangulateLinear(p1[i], p2[i], P1, P2);
    if (!X.allFinite()) continue;
    const Eigen::Vector3d n1 = X, n2 = X - O2;
    const double cosp = n1.dot(n2) / (n1.norm() * n2.norm());
    if (X.z() <= 0 && cosp < kCosNoParallax) continue;
    const Eigen::Vector3d X2 = R * X + t;
    if (X2.z() <= 0 && cosp < kCosNoParallax) continue;
    const Eigen::Vector2d r1 = (K * X).hnormalized() - p1[i], r2 = (K * X2).hnormalized() - p2[i];
    if (r1.squaredNorm() > th2 || r2.squaredNorm() > th2) continue;
    cos_parallax.push_back(cosp);
    ++c.good;
    c.points[i] = X;
    if (cosp < kCosNoParallax) c.triangulated[i] = true;
  }
  if (!cos_parallax.empty()) {
    std::sort(cos_parallax.begin(), cos_parallax.end());
    const size_t idx = std::min<size_t>(50, cos_parallax.size() - 1);
    c.parallax_deg = std::acos(std::clamp(cos_parallax[idx], -1.0, 1.0)) * 180.0 / M_PI;
  }
  return c;
}

double scoreHomography(const Eigen::Matrix3d& H21, const std::vector<Eigen::Vector2d>& p1,
                       const std::vector<Eigen::Vector2d>& p2, double sigma, std::vector<bool>& inlier) {
  const Eigen::Matrix3d H12 = H21.inverse();
  const double th = core::kChi2Mono95, inv_s2 = 1.0 / (sigma * sigma);
  double score = 0;
  inlier.assign(p1.size(), false);
  for (size_t i = 0; i < p1.size(); ++i) {
    bool in = true;
    const Eigen::Vector3d a = H12 * p2[i].homogeneous(), b = H21 * p1[i].homogeneous();
    if (std::abs(a.z()) < 1e-12 || std::abs(b.z()) < 1e-12) continue;
    const double c1 = (a.hnormalized() - p1[i]).squaredNorm() * inv_s2;
    if (c1 > th) in = false;
    else score += th - c1;
    const double c2 = (b.hnormalized() - p2[i]).squaredNorm() * inv_s2;
    if (c2 > th) in = false;
    else score += th - c2;
    inlier[i] = in;
  }
  return score;
}

double scoreFundamental(const Eigen::Matrix3d& F21, const std::vector<Eigen::Vector2d>& p1,
                        const std::vector<Eigen::Vector2d>& p2, double sigma, std::vector<bool>& inlier) {
  const double th = core::kChi2Epipolar95, th_score = core::kChi2Mono95, inv_s2 = 1.0 / (sigma * sigma);
  double score = 0;
  inlier.assign(p1.size(), false);
  for (size_t i = 0; i < p1.size(); ++i) {
    bool in = true;
    const Eigen::Vector3d x1 = p1[i].homogeneous(), x2 = p2[i].homogeneous();
    const Eigen::Vector3d l2 = F21 * x1, l1 = F21.transpose() * x2;  // epipolar lines in image 2 and 1
    const double d2 = l2.dot(x2), d1 = l1.dot(x1);
    const double n2 = l2.head<2>().squaredNorm(), n1 = l1.head<2>().squaredNorm();
    if (n1 < 1e-24 || n2 < 1e-24) continue;
    const double c2 = d2 * d2 / n2 * inv_s2, c1 = d1 * d1 / n1 * inv_s2;
    if (c2 > th) in = false;
    else score += th_score - c2;
    if (c1 > th) in = false;
    else score += th_score - c1;
    inlier[i] = in;
  }
  return score;
}
}  // namespace

Eigen::Matrix3d homographyDlt(const std::vector<Eigen::Vector2d>& p1, const std::vector<Eigen::Vector2d>& p2) {
  Eigen::MatrixXd A(2 * p1.size(), 9);
  for (size_t i = 0; i < p1.size(); ++i) {
    const double u1 = p1[i].x(), v1 = p1[i].y(), u2 = p2[i].x(), v2 = p2[i].y();
    A.row(static_cast<Eigen::Index>(2 * i)) << 0, 0, 0, -u1, -v1, -1, v2 * u1, v2 * v1, v2;
    A.row(static_cast<Eigen::Index>(2 * i + 1)) << u1, v1, 1, 0, 0, 0, -u2 * u1, -u2 * v1, -u2;
  }
  const Eigen::VectorXd h = Eigen::JacobiSVD<Eigen::MatrixXd>(A, Eigen::ComputeFullV).matrixV().col(8);
  Eigen::Matrix3d H;
  H << h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8];
  return H;
}

Eigen::Matrix3d fundamentalEightPoint(const std::vector<Eigen::Vector2d>& p1, const std::vector<Eigen::Vector2d>& p2) {
  Eigen::MatrixXd A(p1.size(), 9);
  for (size_t i = 0; i < p1.size(); ++i) {
    const double u1 = p1[i].x(), v1 = p1[i].y(), u2 = p2[i].x(), v2 = p2[i].y();
    A.row(static_cast<Eigen::Index>(i)) << u2 * u1, u2 * v1, u2, v2 * u1, v2 * v1, v2, u1, v1, 1;
  }
  const Eigen::VectorXd f = Eigen::JacobiSVD<Eigen::MatrixXd>(A, Eigen::ComputeFullV).matrixV().col(8);
  Eigen::Matrix3d F;
  F << f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8];
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(F, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d s = svd.singularValues();
  s[2] = 0;  // rank 2
  return svd.matrixU() * s.asDiagonal() * svd.matrixV().transpose();
}

std::vector<std::pair<int, int>> matchForInitialisation(const Frame& f1, const Frame& f2, double radius_px, double ratio) {
  constexpr int kMaxDistance = 50, kBins = 30;
  const auto& k1 = f1.features.keypoints;
  const auto& k2 = f2.features.keypoints;
  std::vector<int> best_for_2(k2.size(), -1), best_dist_2(k2.size(), std::numeric_limits<int>::max());
  std::vector<int> match12(k1.size(), -1);
  std::vector<int> all2;
  if (radius_px <= 0)
    for (int j = 0; j < static_cast<int>(k2.size()); ++j) all2.push_back(j);
  for (int i = 0; i < static_cast<int>(k1.size()); ++i) {
    const auto& kp = k1[static_cast<size_t>(i)];
    if (kp.octave > 1) continue;  // the finest levels give the most precise two-view geometry
    const std::vector<int> cand =
        radius_px > 0 ? f2.featuresInArea(kp.pt.x, kp.pt.y, radius_px, std::max(0, kp.octave - 1), kp.octave + 1) : all2;
    const cv::Mat d1 = f1.features.descriptors.row(i);
    int best = std::numeric_limits<int>::max(), second = best, best_j = -1;
    for (int j : cand) {
      if (radius_px <= 0 && std::abs(k2[static_cast<size_t>(j)].octave - kp.octave) > 1) continue;
      const int d = features::descriptorDistance(d1.ptr<uint8_t>(), f2.features.descriptors.ptr<uint8_t>(j));
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_j < 0 || best > kMaxDistance || best >= ratio * second) continue;
    match12[static_cast<size_t>(i)] = best_j;
    if (best < best_dist_2[static_cast<size_t>(best_j)]) {
      best_dist_2[static_cast<size_t>(best_j)] = best;
      best_for_2[static_cast<size_t>(best_j)] = i;
    }
  }
  // Mutual best, then rotation consistency: keep the three most populated bins of the angle
  // difference (bins under 10% of the largest are dropped, as ORB-SLAM).
  std::array<std::vector<int>, kBins> bins;
  for (int i = 0; i < static_cast<int>(k1.size()); ++i) {
    const int j = match12[static_cast<size_t>(i)];
    if (j < 0) continue;
    if (best_for_2[static_cast<size_t>(j)] != i) {
      match12[static_cast<size_t>(i)] = -1;
      continue;
    }
    double rot = k1[static_cast<size_t>(i)].angle - k2[static_cast<size_t>(j)].angle;
    if (rot < 0) rot += 360;
    bins[static_cast<size_t>(std::min(kBins - 1, static_cast<int>(rot / (360.0 / kBins))))].push_back(i);
  }
  std::array<size_t, kBins> order;
  for (size_t b = 0; b < kBins; ++b) order[b] = b;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return bins[a].size() != bins[b].size() ? bins[a].size() > bins[b].size() : a < b; });
  const size_t max_count = bins[order[0]].size();
  std::vector<bool> keep_bin(kBins, false);
  for (size_t r = 0; r < 3; ++r)
    if (bins[order[r]].size() >= std::max<size_t>(1, max_count / 10)) keep_bin[order[r]] = true;
  std::vector<std::pair<int, int>> out;
  for (size_t b = 0; b < kBins; ++b)
    if (keep_bin[b])
      for (int i : bins[b]) out.emplace_back(i, match12[static_cast<size_t>(i)]);
  std::sort(out.begin(), out.end());
  return out;
}

void pairPixels(const std::vector<cv::KeyPoint>& k1, const std::vector<cv::KeyPoint>& k2, const std::vector<std::pair<int, int>>& pairs,
                std::vector<cv::Point2f>& p1, std::vector<cv::Point2f>& p2) {
  p1.clear();
  p2.clear();
  for (const auto& [i1, i2] : pairs) {
    p1.push_back(k1[static_cast<size_t>(i1)].pt);
    p2.push_back(k2[static_cast<size_t>(i2)].pt);
  }
}

TwoViewResult reconstructTwoView(const std::vector<cv::Point2f>& q1, const std::vector<cv::Point2f>& q2,
                                 const Camera& cam, const TwoViewOptions& o) {
  TwoViewResult r;
  const size_t n = q1.size();
  if (n < 8 || q2.size() != n) {
    r.reason = "fewer than 8 matches";
    return r;
  }
  std::vector<Eigen::Vector2d> p1, p2;
  for (size_t i = 0; i < n; ++i) {
    p1.emplace_back(q1[i].x, q1[i].y);
    p2.emplace_back(q2[i].x, q2[i].y);
  }
  const Eigen::Matrix3d T1 = normaliser(p1), T2 = normaliser(p2);
  const auto n1 = transformPoints(T1, p1), n2 = transformPoints(T2, p2);
  // The same minimal sets for both models (ORB-SLAM), from a fixed seed.
  uint64_t state = o.seed;
  double best_h = -1, best_f = -1;
  Eigen::Matrix3d H21 = Eigen::Matrix3d::Identity(), F21 = Eigen::Matrix3d::Zero();
  std::vector<bool> in_h, in_f, tmp;
  std::vector<Eigen::Vector2d> s1(8), s2(8);
  for (int it = 0; it < o.ransac_iterations; ++it) {
    std::vector<size_t> pool(n);
    for (size_t i = 0; i < n; ++i) pool[i] = i;
    for (size_t k = 0; k < 8; ++k) {
      const size_t pick = k + static_cast<size_t>(core::splitMix64(state) % (n - k));
      std::swap(pool[k], pool[pick]);
      s1[k] = n1[pool[k]];
      s2[k] = n2[pool[k]];
    }
    const Eigen::Matrix3d H = T2.inverse() * homographyDlt(s1, s2) * T1;
    const Eigen::Matrix3d F = T2.transpose() * fundamentalEightPoint(s1, s2) * T1;
    if (H.allFinite() && std::abs(H.determinant()) > 1e-12) {
      const double sh = scoreHomography(H, p1, p2, o.sigma_px, tmp);
      if (sh > best_h) best_h = sh, H21 = H, in_h = tmp;
    }
    if (F.allFinite()) {
      const double sf = scoreFundamental(F, p1, p2, o.sigma_px, tmp);
      if (sf > best_f) best_f = sf, F21 = F, in_f = tmp;
    }
  }
  // Refit each model on its inliers (normalised least squares) and keep the refit when it scores
  // better: the minimal-set model is only as good as its eight points.
  auto refit = [&](bool homography) {
    const std::vector<bool>& in = homography ? in_h : in_f;
    std::vector<Eigen::Vector2d> a, b;
    for (size_t i = 0; i < n; ++i)
      if (in.size() == n && in[i]) a.push_back(p1[i]), b.push_back(p2[i]);
    if (a.size() < 8) return;
    const Eigen::Matrix3d Ta = normaliser(a), Tb = normaliser(b);
    const auto na = transformPoints(Ta, a), nb = transformPoints(Tb, b);
    if (homography) {
      const Eigen::Matrix3d H = Tb.inverse() * homographyDlt(na, nb) * Ta;
      if (!H.allFinite() || std::abs(H.determinant()) < 1e-12) return;
      const double sh = scoreHomography(H, p1, p2, o.sigma_px, tmp);
      if (sh > best_h) best_h = sh, H21 = H, in_h = tmp;
    } else {
      const Eigen::Matrix3d F = Tb.transpose() * fundamentalEightPoint(na, nb) * Ta;
      if (!F.allFinite()) return;
      const double sf = scoreFundamental(F, p1, p2, o.sigma_px, tmp);
      if (sf > best_f) best_f = sf, F21 = F, in_f = tmp;
    }
  };
  for (int pass = 0; pass < 2; ++pass) refit(true), refit(false);
  r.score_h = std::max(0.0, best_h);
  r.score_f = std::max(0.0, best_f);
  if (r.score_h + r.score_f <= 0) {
    r.reason = "no model explains the matches";
    return r;
  }
  r.ratio_h = r.score_h / (r.score_h + r.score_f);
  Eigen::Matrix3d K;
  K << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1;
  // One model's motion hypotheses, their cheirality checks and the choice among them, on a copy of
  // `r` (the scores).
  auto solve = [&](bool homography) {
    TwoViewResult v = r;
    std::vector<std::pair<Eigen::Matrix3d, Eigen::Vector3d>> hypotheses;
    std::vector<Eigen::Vector3d> plane_normals;  // homography: per hypothesis, camera 1
    const std::vector<bool>* inlier = nullptr;
    double similar_share = 0;
    if (homography) {
      v.model = "homography";
      inlier = &in_h;
      similar_share = 0.75;
      cv::Mat Hcv(3, 3, CV_64F), Kcv(3, 3, CV_64F);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) Hcv.at<double>(i, j) = H21(i, j), Kcv.at<double>(i, j) = K(i, j);
      std::vector<cv::Mat> Rs, ts, normals;
      cv::decomposeHomographyMat(Hcv, Kcv, Rs, ts, normals);
      for (size_t k = 0; k < Rs.size(); ++k) {
        Eigen::Matrix3d R;
        Eigen::Vector3d t;
        for (int i = 0; i < 3; ++i) {
          t[i] = ts[k].at<double>(i);
          for (int j = 0; j < 3; ++j) R(i, j) = Rs[k].at<double>(i, j);
        }
        if (t.norm() < 1e-9) continue;  // a pure rotation gives no structure
        hypotheses.emplace_back(R, t);
        plane_normals.emplace_back(normals[k].at<double>(0), normals[k].at<double>(1), normals[k].at<double>(2));
      }
    } else {
      v.model = "fundamental";
      inlier = &in_f;
      similar_share = 0.7;
      const Eigen::Matrix3d E = K.transpose() * F21 * K;
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(E, Eigen::ComputeFullU | Eigen::ComputeFullV);
      const Eigen::Matrix3d U = svd.matrixU(), V = svd.matrixV();
      Eigen::Matrix3d W;
      W << 0, -1, 0, 1, 0, 0, 0, 0, 1;
      Eigen::Matrix3d Ra = U * W * V.transpose(), Rb = U * W.transpose() * V.transpose();
      if (Ra.determinant() < 0) Ra = -Ra;
      if (Rb.determinant() < 0) Rb = -Rb;
      const Eigen::Vector3d t = U.col(2).normalized();
      hypotheses = {{Ra, t}, {Ra, -t}, {Rb, t}, {Rb, -t}};
    }
    for (bool b : *inlier) v.inliers += b ? 1 : 0;
    int best = -1, best_good = 0;
    std::vector<MotionCheck> checks;
    for (size_t k = 0; k < hypotheses.size(); ++k) {
      checks.push_back(checkMotion(hypotheses[k].first, hypotheses[k].second, p1, p2, *inlier, K, o.sigma_px));
      if (checks.back().good > best_good) best_good = checks.back().good, best = static_cast<int>(k);
    }
    for (size_t k = 0; k < checks.size(); ++k)
      core::logDebug("two-view " + v.model + " hypothesis " + std::to_string(k) + ": " + std::to_string(checks[k].good) +
                     " good points, parallax " + std::to_string(checks[k].parallax_deg) + " deg" +
                     (k < plane_normals.size() ? ", plane normal z " + std::to_string(plane_normals[k].z()) : std::string()));
    int similar = 0;
    // A rival counts only with parallax of its own: a hypothesis whose points barely move passes the
    // cheirality test without meaning anything (a homography's low-translation decompositions).
    for (const auto& c : checks) similar += c.good > similar_share * best_good && c.parallax_deg >= o.min_parallax_deg ? 1 : 0;
    const int min_good = std::max(static_cast<int>(0.9 * v.inliers), o.min_triangulated);
    if (best < 0 || best_good < min_good) {
      v.reason = v.model + ": " + std::to_string(best_good) + " of " + std::to_string(v.inliers) +
                 " inliers triangulate (need " + std::to_string(min_good) + ")";
      return v;
    }
    if (similar > 1 && o.prefer_fronto_parallel_plane && !plane_normals.empty()) {
      // Among the rivals, the plane that faces the camera, if clearly so.
      std::vector<std::pair<double, int>> facing;
      for (size_t k = 0; k < checks.size(); ++k)
        if (checks[k].good > similar_share * best_good && checks[k].parallax_deg >= o.min_parallax_deg)
          facing.emplace_back(std::abs(plane_normals[k].z()) / plane_normals[k].norm(), static_cast<int>(k));
      std::sort(facing.rbegin(), facing.rend());
      if (facing.size() >= 2 && facing[0].first - facing[1].first > 0.1) {
        best = facing[0].second;
        similar = 1;
        v.disambiguated = true;
      }
    }
    if (similar > 1) {
      v.reason = v.model + ": ambiguous motion (" + std::to_string(similar) + " hypotheses explain the matches)";
      return v;
    }
    const MotionCheck& c = checks[static_cast<size_t>(best)];
    v.parallax_deg = c.parallax_deg;
    if (c.parallax_deg < o.min_parallax_deg) {
      v.reason = v.model + ": parallax " + std::to_string(c.parallax_deg) + " deg is too low";
      return v;
    }
    // Unit baseline (a homography's translation comes scaled by the plane distance).
    const double scale = 1.0 / hypotheses[static_cast<size_t>(best)].second.norm();
    v.T_21.linear() = hypotheses[static_cast<size_t>(best)].first;
    v.T_21.translation() = hypotheses[static_cast<size_t>(best)].second * scale;
    v.points = c.points;
    for (auto& X : v.points) X *= scale;
    v.good = c.triangulated;
    for (bool g : v.good) v.triangulated += g ? 1 : 0;
    if (v.triangulated < o.min_triangulated) {
      v.reason = v.model + ": only " + std::to_string(v.triangulated) + " points with parallax";
      return v;
    }
    v.ok = true;
    return v;
  };
  const bool first = r.ratio_h > o.homography_ratio;
  TwoViewResult chosen = solve(first);
  if (chosen.ok || !o.other_model_on_failure) return chosen;
  TwoViewResult other = solve(!first);
  if (other.ok) {
    other.other_model = true;
    return other;
  }
  chosen.reason += "; " + other.reason;
  if (!o.planar_subset_on_failure) return chosen;
  std::vector<unsigned char> mask;
  const cv::Mat H = cv::findHomography(q1, q2, cv::RANSAC, 4.0, mask, 2000, 0.999);
  std::vector<size_t> subset;
  std::vector<cv::Point2f> plane1, plane2;
  for (size_t i = 0; !H.empty() && i < n; ++i)
    if (mask[i]) subset.push_back(i), plane1.push_back(q1[i]), plane2.push_back(q2[i]);
  if (static_cast<int>(subset.size()) < o.min_triangulated) {
    chosen.reason += "; the dominant plane has only " + std::to_string(subset.size()) + " matches";
    return chosen;
  }
  TwoViewOptions inner = o;
  inner.planar_subset_on_failure = false;
  TwoViewResult p = reconstructTwoView(plane1, plane2, cam, inner);
  if (!p.ok) {
    chosen.reason += "; on the dominant plane's " + std::to_string(subset.size()) + " matches: " + p.reason;
    return chosen;
  }
  // Back to the caller's match indices.
  TwoViewResult out = p;
  out.planar_subset = static_cast<int>(subset.size());
  out.points.assign(n, Eigen::Vector3d::Zero());
  out.good.assign(n, false);
  for (size_t k = 0; k < subset.size(); ++k) {
    out.points[subset[k]] = p.points[k];
    out.good[subset[k]] = p.good[k];
  }
  return out;
}

}  // namespace orbis::tracking
