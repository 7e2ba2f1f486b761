#include "orbis/sim/Route.h"

#include <algorithm>
#include <cmath>

#include "orbis/core/Error.h"

namespace orbis::sim {

Eigen::Isometry3d KinematicState::pose() const {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = position;
  return T;
}

std::vector<Eigen::Vector2d> offsetPolyline(const std::vector<Eigen::Vector2d>& p, double off) {
  std::vector<Eigen::Vector2d> out;
  const size_t n = p.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d din = i > 0 ? (p[i] - p[i - 1]).normalized() : (p[1] - p[0]).normalized();
    const Eigen::Vector2d dout = i + 1 < n ? (p[i + 1] - p[i]).normalized() : din;
    const Eigen::Vector2d rin(din.y(), -din.x()), rout(dout.y(), -dout.x());
    const double k = 1 + rin.dot(rout);
    out.push_back(k < 1e-6 ? Eigen::Vector2d(p[i] + off * rout) : Eigen::Vector2d(p[i] + off * (rin + rout) / k));
  }
  return out;
}

Route::Route(const std::vector<Eigen::Vector2d>& wp_in, double z, double radius, const SpeedLimits& L) : z_(z) {
  std::vector<Eigen::Vector2d> wp;
  for (const auto& w : wp_in)
    if (wp.empty() || (w - wp.back()).norm() > 1e-6) wp.push_back(w);
  if (wp.size() < 2) throw core::ConfigError("a route needs at least two distinct waypoints");
  // Build line/arc segments; each corner's arc is tangent to both neighbouring lines.
  Eigen::Vector2d cursor = wp[0];
  double s = 0;
  auto addLine = [&](const Eigen::Vector2d& to) {
    const double len = (to - cursor).norm();
    if (len < 1e-9) return;
    Segment seg;
    seg.s0 = s;
    seg.length = len;
    seg.start = cursor;
    seg.direction = (to - cursor) / len;
    segments_.push_back(seg);
    s += len;
    cursor = to;
  };
  for (size_t i = 1; i + 1 < wp.size(); ++i) {
    const Eigen::Vector2d din = (wp[i] - wp[i - 1]).normalized(), dout = (wp[i + 1] - wp[i]).normalized();
    const double cross = din.x() * dout.y() - din.y() * dout.x();
    const double angle = std::atan2(cross, din.dot(dout));  // signed turn
    if (std::abs(angle) < 1e-6) continue;
    // Tangent length for the radius, limited to half of each adjacent segment.
    double r = radius;
    const double room = 0.5 * std::min((wp[i] - cursor).norm(), (wp[i + 1] - wp[i]).norm());
    double tangent = r * std::tan(std::abs(angle) / 2);
    if (tangent > room) {
      tangent = room;
      r = tangent / std::tan(std::abs(angle) / 2);
    }
    addLine(wp[i] - din * tangent);
    Segment arc;
    arc.arc = true;
    arc.s0 = s;
    arc.radius = r;
    arc.turn = angle > 0 ? 1 : -1;
    const Eigen::Vector2d left(-din.y(), din.x());
    arc.centre = cursor + arc.turn * r * left;
    const Eigen::Vector2d rel = cursor - arc.centre;
    arc.angle0 = std::atan2(rel.y(), rel.x());
    arc.length = r * std::abs(angle);
    segments_.push_back(arc);
    s += arc.length;
    cursor = wp[i] + dout * tangent;
  }
  addLine(wp.back());

  // Speed profile: curvature limit, then acceleration limits forward and backward.
  const double ds = 0.25;
  const size_t n = static_cast<size_t>(std::ceil(s / ds)) + 1;
  s_.resize(n);
  std::vector<double> curvature(n, 0.0);
  for (size_t i = 0; i < n; ++i) {
    s_[i] = std::min(s, i * ds);
    // Curvature of the cells on either side, so that no cell entering an arc is too fast.
    Eigen::Vector2d p;
    double h;
    for (double probe : {s_[i] - ds, s_[i], s_[i] + ds}) {
      double kp;
      geometry(std::clamp(probe, 0.0, s), p, h, kp);
      if (std::abs(kp) > std::abs(curvature[i])) curvature[i] = kp;
    }
  }
  std::vector<bool> fast(n, false);
  auto profile = [&]() {
    v_.assign(n, 0.0);
    for (size_t i = 0; i < n; ++i) {
      const double f = fast[i] ? 2.5 : 1.0;
      double v = L.max_speed_m_s;
      if (std::abs(curvature[i]) > 1e-9)
        v = std::min({v, f * L.max_turn_speed_m_s, std::sqrt(f * L.max_lateral_accel_m_s2 / std::abs(curvature[i]))});
      v_[i] = v;
    }
    v_[0] = std::min(v_[0], L.start_speed_m_s);
    for (size_t i = 1; i < n; ++i)
      v_[i] = std::min(v_[i], std::sqrt(v_[i - 1] * v_[i - 1] + 2 * L.max_accel_m_s2 * (s_[i] - s_[i - 1])));
    for (size_t i = n - 1; i-- > 0;)
      v_[i] = std::min(v_[i], std::sqrt(v_[i + 1] * v_[i + 1] + 2 * L.max_accel_m_s2 * (s_[i + 1] - s_[i])));
    times_.assign(n, 0.0);
    for (size_t i = 1; i < n; ++i) times_[i] = times_[i - 1] + 2 * (s_[i] - s_[i - 1]) / (v_[i] + v_[i - 1]);
  };
  profile();
  if (!L.fast_windows_s.empty()) {
    for (size_t i = 0; i < n; ++i)
      for (const auto& [a, b] : L.fast_windows_s) fast[i] = fast[i] || (times_[i] >= a && times_[i] < b);
    profile();
  }
}

void Route::geometry(double s, Eigen::Vector2d& p, double& heading, double& curvature) const {
  const auto it = std::upper_bound(segments_.begin(), segments_.end(), s,
                                   [](double value, const Segment& seg) { return value < seg.s0; });
  const Segment& seg = it == segments_.begin() ? segments_.front() : *(it - 1);
  const double u = std::clamp(s - seg.s0, 0.0, seg.length);
  if (!seg.arc) {
    p = seg.start + u * seg.direction;
    heading = std::atan2(seg.direction.y(), seg.direction.x());
    curvature = 0;
    return;
  }
  const double a = seg.angle0 + seg.turn * u / seg.radius;
  p = seg.centre + seg.radius * Eigen::Vector2d(std::cos(a), std::sin(a));
  heading = a + seg.turn * M_PI / 2;
  curvature = seg.turn / seg.radius;
}

KinematicState Route::at(double t) const {
  t = std::clamp(t, 0.0, duration());
  size_t i = static_cast<size_t>(std::upper_bound(times_.begin(), times_.end(), t) - times_.begin());
  i = std::clamp<size_t>(i, 1, times_.size() - 1) - 1;
  // Constant acceleration inside the cell (v^2 linear in s).
  const double cell = s_[i + 1] - s_[i];
  const double a = cell > 0 ? (v_[i + 1] * v_[i + 1] - v_[i] * v_[i]) / (2 * cell) : 0.0;
  const double tau = t - times_[i];
  const double v = v_[i] + a * tau;
  const double s = std::min(s_[i] + v_[i] * tau + 0.5 * a * tau * tau, s_.back());
  KinematicState k;
  Eigen::Vector2d p;
  double heading, curvature;
  geometry(s, p, heading, curvature);
  const Eigen::Vector2d tangent(std::cos(heading), std::sin(heading)), normal(-tangent.y(), tangent.x());
  k.position = Eigen::Vector3d(p.x(), p.y(), z_);
  k.yaw = heading;
  k.speed = v;
  k.s = s;
  k.velocity = Eigen::Vector3d(v * tangent.x(), v * tangent.y(), 0);
  const Eigen::Vector2d acc = a * tangent + v * v * curvature * normal;
  k.acceleration = Eigen::Vector3d(acc.x(), acc.y(), 0);
  k.yaw_rate = v * curvature;
  return k;
}

}  // namespace orbis::sim
