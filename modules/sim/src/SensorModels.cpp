#include "orbis/sim/SensorModels.h"

#include <cmath>

namespace orbis::sim {

ImuModel::ImuModel(const SimImuParams& p, uint64_t seed) : p_(p), rng_(Random::derived(seed, 0x1111)) {}

ImuSample ImuModel::sample(double t, const KinematicState& k, double dt) {
  ImuSample s;
  s.t = t;
  const Eigen::Matrix3d R = k.pose().linear();  // body to world
  s.true_gyro = Eigen::Vector3d(0, 0, k.yaw_rate);
  s.true_accel = R.transpose() * (k.acceleration + Eigen::Vector3d(0, 0, p_.gravity_m_s2));
  const double sg = p_.gyro_noise_density * std::sqrt(p_.rate_hz), sa = p_.accel_noise_density * std::sqrt(p_.rate_hz);
  const double wg = p_.gyro_random_walk * std::sqrt(std::max(dt, 0.0)), wa = p_.accel_random_walk * std::sqrt(std::max(dt, 0.0));
  for (int i = 0; i < 3; ++i) {
    bg_[i] += rng_.gaussian(wg);
    ba_[i] += rng_.gaussian(wa);
  }
  s.gyro_bias = bg_;
  s.accel_bias = ba_;
  s.gyro = s.true_gyro + bg_ + Eigen::Vector3d(rng_.gaussian(sg), rng_.gaussian(sg), rng_.gaussian(sg));
  s.accel = s.true_accel + ba_ + Eigen::Vector3d(rng_.gaussian(sa), rng_.gaussian(sa), rng_.gaussian(sa));
  return s;
}

GpsModel::GpsModel(const SimGpsParams& p, const io::LocalEnuFrame& frame, uint64_t seed)
    : p_(p), frame_(frame), rng_(Random::derived(seed, 0x2222)) {
  outages_ = parseIntervals(p.outages, "[sim_gps] outages");
  canyons_ = parseIntervals(p.canyons, "[sim_gps] canyons");
}

GpsSample GpsModel::sample(double t_rel, double t_unix, const KinematicState& k, double dt) {
  GpsSample s;
  s.true_enu = k.pose() * Eigen::Vector3d(p_.lever_x_m, p_.lever_y_m, p_.lever_z_m);
  s.outage = inAny(outages_, t_rel);
  s.canyon = !s.outage && inAny(canyons_, t_rel);
  // White noise, or first-order Gauss-Markov with the configured correlation time.
  const double scale = s.canyon ? p_.canyon_sigma_factor : 1.0;
  const Eigen::Vector3d sigma(p_.sigma_horizontal_m * scale, p_.sigma_horizontal_m * scale, p_.sigma_vertical_m * scale);
  Eigen::Vector3d draw(rng_.gaussian(), rng_.gaussian(), rng_.gaussian());
  if (p_.correlation_time_s > 0 && !first_) {
    const double phi = std::exp(-dt / p_.correlation_time_s);
    error_ = phi * error_ + std::sqrt(1 - phi * phi) * sigma.cwiseProduct(draw);
  } else {
    error_ = sigma.cwiseProduct(draw);
  }
  first_ = false;
  const double jump_draw = rng_.uniform(), jump_angle = rng_.uniform(0, 2 * M_PI);
  Eigen::Vector3d reported = s.true_enu + error_;
  if (s.canyon && jump_draw < p_.canyon_jump_probability) {
    s.jump = true;
    reported += p_.canyon_jump_m * Eigen::Vector3d(std::cos(jump_angle), std::sin(jump_angle), 0);
  }
  s.fix.time_s = t_unix;
  s.fix.satellites = s.outage ? 0 : (s.canyon ? 5 : 9);
  if (s.outage) {
    s.fix.fix_quality = io::kFixInvalid;
    s.fix.latitude_deg = s.fix.longitude_deg = 0;
    s.fix.altitude_m = 0;
    s.fix.hdop = 99.9;
    s.reported_enu = Eigen::Vector3d::Constant(NAN);
    return s;
  }
  const Eigen::Vector3d geo = frame_.toGeodetic(reported);
  s.fix.latitude_deg = geo.x();
  s.fix.longitude_deg = geo.y();
  s.fix.altitude_m = geo.z();
  s.fix.fix_quality = p_.fix_quality;
  s.fix.hdop = s.canyon ? p_.canyon_hdop : p_.hdop;
  s.reported_enu = reported;
  return s;
}

}  // namespace orbis::sim
