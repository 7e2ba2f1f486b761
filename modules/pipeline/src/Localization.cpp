#include "orbis/pipeline/Localization.h"

#include <algorithm>
#include <cmath>

namespace orbis::pipeline {

void LocalizationParams::describe(core::ParamTable& t) {
  t.add("map", map, "map id of the map file to localise on (-1: the map that was current when it was saved)").min(-1);
  t.add("start_s", start_s, "success-rate segments: the log's first seconds are the start").min(0);
  t.add("turn_rate_deg_s", turn_rate_deg_s, "success-rate segments: a frame rotating faster than this is in a turn").min(0.1);
  t.add("turn_window_s", turn_window_s, "success-rate segments: window of the rotation rate").min(0.1);
}

std::vector<std::string> classifySegments(const std::vector<double>& t, const std::vector<std::optional<Eigen::Isometry3d>>& T,
                                          const LocalizationParams& p) {
  std::vector<std::string> out(t.size(), "unknown");
  if (t.empty()) return out;
  std::vector<size_t> with_pose;
  for (size_t i = 0; i < t.size(); ++i)
    if (i < T.size() && T[i]) with_pose.push_back(i);
  const double half = p.turn_window_s / 2;
  for (size_t i = 0; i < t.size(); ++i) {
    if (t[i] - t.front() < p.start_s) {
      out[i] = "start";
      continue;
    }
    if (with_pose.empty()) continue;
    // The localised poses at or before t - w/2 and at or after t + w/2 (the nearest ones; the
    // first / last localised pose when the window runs past them).
    auto after = std::lower_bound(with_pose.begin(), with_pose.end(), t[i] + half, [&](size_t k, double x) { return t[k] < x; });
    auto before = std::upper_bound(with_pose.begin(), with_pose.end(), t[i] - half, [&](double x, size_t k) { return x < t[k]; });
    const size_t a = before == with_pose.begin() ? with_pose.front() : *(before - 1);
    const size_t b = after == with_pose.end() ? with_pose.back() : *after;
    const double span = t[b] - t[a];
    if (span < half || span > 3 * p.turn_window_s || t[a] > t[i] + half || t[b] < t[i] - half) continue;
    const double angle = Eigen::AngleAxisd(T[a]->linear().transpose() * T[b]->linear()).angle();
    out[i] = angle * 180 / M_PI / span > p.turn_rate_deg_s ? "turn" : "straight";
  }
  return out;
}

nlohmann::json segmentRates(const std::vector<std::string>& segments, const std::vector<bool>& localised) {
  nlohmann::json j = nlohmann::json::object();
  for (const char* name : {"start", "turn", "straight", "unknown"}) {
    size_t n = 0, ok = 0;
    for (size_t i = 0; i < segments.size(); ++i)
      if (segments[i] == name) {
        ++n;
        ok += i < localised.size() && localised[i] ? 1 : 0;
      }
    j[name] = {{"frames", n}, {"localised", ok}, {"rate", n ? nlohmann::json(static_cast<double>(ok) / n) : nlohmann::json()}};
  }
  return j;
}

}  // namespace orbis::pipeline
