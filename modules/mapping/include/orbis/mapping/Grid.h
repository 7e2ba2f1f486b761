/** \file Grid.h
 * A 2D log-odds occupancy grid on the ground plane of a gravity-aligned map frame (x, y; z up),
 * updated per keyframe: obstacle points between the height limits are hits, every cell on the ray
 * from the sensor to an observed point (obstacle or ground) is a miss, as RTAB-Map's grid with
 * ray tracing. Saved in the ROS map_server convention (PGM + YAML) and as an MRPT .gridmap.
 */
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "orbis/core/Params.h"

namespace orbis::mapping {

struct GridParams : core::ParamsBase<GridParams> {
  bool enabled = true;
  double cell_m = 0.05;                ///< cell size
  double min_obstacle_height_m = 0.2;  ///< obstacles: non-ground points from this height ...
  double max_obstacle_height_m = 2.0;  ///< ... up to this one (above the ground plane z = 0)
  double max_range_m = 15.0;           ///< points farther from the sensor (horizontally) are not used
  bool ray_tracing = true;             ///< free space along the rays from the sensor
  double hit_log_odds = 0.85;          ///< OctoMap's default hit probability 0.7
  double miss_log_odds = -0.4;         ///< OctoMap's default miss probability 0.4
  double min_log_odds = -2.0, max_log_odds = 3.5;  ///< clamping (OctoMap: 0.12 and 0.97)
  double occupied_log_odds = 0.0;      ///< a cell is occupied above this log-odds (0: even odds, one unopposed hit)
  double occupied_thresh = 0.65;       ///< written to grid.yaml (map_server's reading of the trinary image)
  double free_thresh = 0.196;          ///< ... likewise
  std::string section() const override { return "grid"; }
  std::string description() const override { return "2D occupancy grid: obstacles between height limits, free space by ray tracing, log-odds"; }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;
};

class OccupancyGrid {
 public:
  explicit OccupancyGrid(const GridParams& p) : p_(p) {}
  /** One scan: `sensor` (map frame) and the points' map-frame positions, `obstacle[i]` true for a
   * hit, false for a ground point (free). Points outside max_range_m are ignored. The grid grows
   * to fit. */
  void insert(const Eigen::Vector3d& sensor, const std::vector<Eigen::Vector3f>& points, const std::vector<bool>& obstacle);

  int width() const { return width_; }
  int height() const { return height_; }
  double cellSize() const { return p_.cell_m; }
  /** Map-frame position of cell (0, 0)'s lower-left corner. */
  Eigen::Vector2d origin() const { return Eigen::Vector2d(x0_ * p_.cell_m, y0_ * p_.cell_m); }
  /** Log-odds of the cell holding (x, y); 0 (unknown) outside. */
  float logOdds(double x, double y) const;
  bool known(int cx, int cy) const;
  /** Probability of occupancy of cell (cx, cy) counted from origin(); 0.5 when unknown. */
  double probability(int cx, int cy) const;
  enum class State { Unknown, Free, Occupied, Uncertain };
  State state(int cx, int cy) const;
  struct Counts {
    size_t occupied = 0, free = 0, unknown = 0;
  };
  Counts counts() const;
  /** Centres of the occupied cells (map frame). */
  std::vector<Eigen::Vector2d> occupiedCells() const;

  /** map_server: `<stem>.pgm` (trinary: 0 occupied, 254 free, 205 unknown; row 0 at the top, the
   * largest y) and `<stem>.yaml` (image, resolution, origin [x, y, 0] in the map frame, negate 0,
   * thresholds). Throws core::IoError naming the file. */
  void saveRos(const std::string& pgm_path, const std::string& yaml_path) const;
  /** MRPT's COccupancyGridMap2D (cells hold p(free)), serialised to a .gridmap file (gzip), as
   * MRPT's apps read it. */
  void saveMrpt(const std::string& path) const;

 private:
  void grow(int64_t cx0, int64_t cy0, int64_t cx1, int64_t cy1);
  void update(int64_t gx, int64_t gy, double delta);
  GridParams p_;
  int64_t x0_ = 0, y0_ = 0;  ///< global index of cell (0, 0)
  int width_ = 0, height_ = 0;
  std::vector<float> cells_;    ///< log-odds
  std::vector<uint8_t> seen_;   ///< touched at least once
};

}  // namespace orbis::mapping
