/** \file Localization.h
 * `orbis localize`: the parameters of localisation on a saved map and the per-segment success
 * rate the orchard stereo SLAM paper reports (its Table 6: start, turns, straight rows).
 *
 * Segments are classified from the trajectory itself: the first `start_s` seconds are "start";
 * after that a frame is in a "turn" when the camera rotates faster than `turn_rate_deg_s` over a
 * window of `turn_window_s` around it (the rotation between the localised poses that bracket the
 * window, so a frame that is not localised inherits the rate of the poses around it), else on a
 * "straight" stretch; "unknown" when no localised pose brackets it within three windows (a long
 * stretch without localisation, the end of the log).
 */
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "orbis/core/Params.h"

namespace orbis::pipeline {

struct LocalizationParams : core::ParamsBase<LocalizationParams> {
  int map = -1;                  ///< map id of the file to localise on (-1: the map that was current when it was saved)
  double start_s = 5.0;          ///< the "start" segment: the log's first seconds
  double turn_rate_deg_s = 5.0;  ///< faster rotation than this is a turn
  double turn_window_s = 2.0;    ///< over this window
  std::string section() const override { return "localization"; }
  std::string description() const override { return "orbis localize: which saved map, and the segments of the success rates"; }
  void describe(core::ParamTable& t) override;
};

/** "start", "turn", "straight" or "unknown" per frame; `T_wc` holds the localised poses (nullopt
 * where the frame was not localised); times ascending. */
std::vector<std::string> classifySegments(const std::vector<double>& time_s, const std::vector<std::optional<Eigen::Isometry3d>>& T_wc,
                                          const LocalizationParams& params);

/** {"start": {"frames", "localised", "rate"}, "turn": ..., "straight": ..., "unknown": ...}. */
nlohmann::json segmentRates(const std::vector<std::string>& segments, const std::vector<bool>& localised);

}  // namespace orbis::pipeline
