#include "orbis/pipeline/SensorSync.h"

#include <algorithm>
#include <cmath>

namespace orbis::pipeline {

void SyncParams::describe(core::ParamTable& t) {
  t.add("lookahead_s", lookahead_s, "hold each frame until the log is this far past it, so that the GPS fixes around it have arrived (at least half [gnss] prior_smoothing_s plus max_interpolation_gap_s for the same priors as an offline pass)").min(0);
  t.add("log_disorder_s", log_disorder_s, "how much earlier than the newest time stamp an observation may still come in the log").min(0);
  t.add("gps_mode", gps_mode, "the frame's own GPS position (keyframe events): interpolate between the fixes around it, or the nearest fix").oneOf({"interpolate", "nearest"});
  t.add("gps_nearest_tolerance_s", gps_nearest_tolerance_s, "nearest: largest time between the frame and its fix").min(0);
  t.add("max_held_frames", max_held_frames, "most frames held back waiting for the lookahead (a log whose clock stalls); older ones are released early").min(1);
}

SensorSync::SensorSync(const SyncParams& p, const gnss::GnssParams& g) : params_(p), filter_(g), track_(g.max_interpolation_gap_s) {
  params_.validate();
}

void SensorSync::addTime(double t) { latest_time_ = std::max(latest_time_, t); }

void SensorSync::addGps(const io::GpsFix& fix, const Eigen::Vector3d& antenna) {
  gps_.push_back({fix, antenna});
  latest_gps_time_ = std::max(latest_gps_time_, fix.time_s);
  if (auto e = filter_.add(fix)) track_.add(*e);
}

void SensorSync::addImu(const inertial::ImuSample& s) {
  imu_.push_back(s);
  imu_pending_.push_back(s);
}

void SensorSync::addFrame(PreparedFrame&& f) { frames_.push_back(std::move(f)); }

std::vector<SyncedFrame> SensorSync::release(bool end) {
  std::vector<SyncedFrame> out;
  // The log has certainly passed `covered`: the newest GPS time, or any sensor's newest time less
  // the disorder the log may have.
  const double covered = std::max(latest_gps_time_, latest_time_ - params_.log_disorder_s);
  while (!frames_.empty()) {
    const double t = frames_.front().time_s;
    const bool due = covered >= t + params_.lookahead_s;
    const bool forced = static_cast<int>(frames_.size()) > params_.max_held_frames;
    if (!due && !forced && !end) break;
    if (!due) ++released_early_;
    SyncedFrame s;
    s.frame = std::move(frames_.front());
    frames_.pop_front();
    s.gps = std::move(gps_);
    s.imu = std::move(imu_);
    gps_.clear();
    imu_.clear();
    // The frame's own sensor data.
    while (!imu_pending_.empty() && imu_pending_.front().time_s <= t) {
      if (imu_pending_.front().time_s > last_frame_time_) s.imu_since_previous_frame.push_back(imu_pending_.front());
      imu_pending_.pop_front();
    }
    if (params_.gps_mode == "nearest") {
      const auto& fixes = track_.fixes();
      auto it = std::lower_bound(fixes.begin(), fixes.end(), t, [](const gnss::EnuFix& f, double v) { return f.time_s < v; });
      const gnss::EnuFix* best = nullptr;
      for (auto c : {it, it == fixes.begin() ? fixes.end() : it - 1})
        if (c != fixes.end() && std::abs(c->time_s - t) <= params_.gps_nearest_tolerance_s &&
            (!best || std::abs(c->time_s - t) < std::abs(best->time_s - t)))
          best = &*c;
      if (best) s.frame.frame.sensors.gps = *best;
    } else {
      s.frame.frame.sensors.gps = track_.at(t);
    }
    s.frame.frame.sensors.imu = s.imu_since_previous_frame;
    last_frame_time_ = t;
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace orbis::pipeline
