#include "orbis/mapping/Grid.h"

#include <mrpt/io/CFileGZOutputStream.h>
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/serialization/CArchive.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include "orbis/core/Error.h"

namespace orbis::mapping {

void GridParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "build the 2D occupancy grid (map/grid.pgm + grid.yaml, map/grid.gridmap)");
  t.add("cell_m", cell_m, "cell size").range(0.01, 5);
  t.add("min_obstacle_height_m", min_obstacle_height_m, "obstacles: points that are not ground, from this height above the ground plane ...");
  t.add("max_obstacle_height_m", max_obstacle_height_m, "... up to this height (higher points, canopies and ceilings, are not obstacles)");
  t.add("max_range_m", max_range_m, "points farther from the sensor, horizontally, are not used").min(0.1);
  t.add("ray_tracing", ray_tracing, "mark the cells on each ray from the sensor to an observed point as free");
  t.add("hit_log_odds", hit_log_odds, "log-odds added to an obstacle's cell (OctoMap's default: 0.85, p = 0.7)").min(1e-3);
  t.add("miss_log_odds", miss_log_odds, "log-odds added to a free cell (OctoMap's default: -0.4, p = 0.4)").max(-1e-3);
  t.add("min_log_odds", min_log_odds, "clamping of a cell's log-odds, lower bound").max(0);
  t.add("max_log_odds", max_log_odds, "... upper bound").min(0);
  t.add("occupied_log_odds", occupied_log_odds, "a cell is occupied above this log-odds (0: even odds, as RTAB-Map's GridGlobal/OccupancyThr 0.5; between 0 and it a cell is neither occupied nor free)").min(0);
  t.add("occupied_thresh", occupied_thresh, "written to grid.yaml for map_server's reading of the trinary image (a cell of the grid is occupied above even odds, free below)").range(0.5, 1);
  t.add("free_thresh", free_thresh, "... likewise (map_server reads 205, unknown, as neither when free_thresh <= 0.196)").range(0, 0.5);
}

void GridParams::checkConsistency(std::vector<std::string>& problems) const {
  if (max_obstacle_height_m <= min_obstacle_height_m) problems.push_back("[grid] max_obstacle_height_m must exceed min_obstacle_height_m");
  if (occupied_log_odds >= max_log_odds) problems.push_back("[grid] occupied_log_odds must be below max_log_odds (no cell could be occupied)");
}

namespace {
int64_t index(double v, double cell) { return static_cast<int64_t>(std::floor(v / cell)); }
double toProbability(double l) { return 1.0 - 1.0 / (1.0 + std::exp(l)); }
}  // namespace

void OccupancyGrid::grow(int64_t cx0, int64_t cy0, int64_t cx1, int64_t cy1) {
  if (width_ > 0 && cx0 >= x0_ && cy0 >= y0_ && cx1 < x0_ + width_ && cy1 < y0_ + height_) return;
  const int64_t margin = static_cast<int64_t>(std::ceil(5.0 / p_.cell_m));  // grow in steps of 5 m
  int64_t nx0 = cx0, ny0 = cy0, nx1 = cx1, ny1 = cy1;
  if (width_ > 0) {
    nx0 = std::min(nx0, x0_), ny0 = std::min(ny0, y0_);
    nx1 = std::max(nx1, x0_ + width_ - 1), ny1 = std::max(ny1, y0_ + height_ - 1);
  }
  if (nx0 < x0_ || width_ == 0) nx0 -= margin;
  if (ny0 < y0_ || width_ == 0) ny0 -= margin;
  if (nx1 >= x0_ + width_ || width_ == 0) nx1 += margin;
  if (ny1 >= y0_ + height_ || width_ == 0) ny1 += margin;
  const int w = static_cast<int>(nx1 - nx0 + 1), h = static_cast<int>(ny1 - ny0 + 1);
  if (static_cast<double>(w) * h > 4e8) throw core::Error("occupancy grid: more than 400 million cells (" + std::to_string(w) + " x " + std::to_string(h) + "); raise [grid] cell_m or lower max_range_m");
  std::vector<float> cells(static_cast<size_t>(w) * static_cast<size_t>(h), 0.0f);
  std::vector<uint8_t> seen(cells.size(), 0);
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x) {
      const size_t from = static_cast<size_t>(y * width_ + x);
      const size_t to = static_cast<size_t>((y0_ + y - ny0) * w + (x0_ + x - nx0));
      cells[to] = cells_[from];
      seen[to] = seen_[from];
    }
  cells_.swap(cells);
  seen_.swap(seen);
  x0_ = nx0, y0_ = ny0, width_ = w, height_ = h;
}

void OccupancyGrid::update(int64_t gx, int64_t gy, double delta) {
  const size_t i = static_cast<size_t>((gy - y0_) * width_ + (gx - x0_));
  cells_[i] = static_cast<float>(std::clamp(cells_[i] + delta, p_.min_log_odds, p_.max_log_odds));
  seen_[i] = 1;
}

void OccupancyGrid::insert(const Eigen::Vector3d& sensor, const std::vector<Eigen::Vector3f>& points, const std::vector<bool>& obstacle) {
  const double c = p_.cell_m;
  const int64_t sx = index(sensor.x(), c), sy = index(sensor.y(), c);
  int64_t x0 = sx, y0 = sy, x1 = sx, y1 = sy;
  std::vector<std::pair<int64_t, int64_t>> ends;
  std::vector<bool> hit;
  ends.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f& p = points[i];
    if (!p.allFinite() || std::hypot(p.x() - sensor.x(), p.y() - sensor.y()) > p_.max_range_m) continue;
    const int64_t gx = index(p.x(), c), gy = index(p.y(), c);
    ends.emplace_back(gx, gy);
    hit.push_back(obstacle[i]);
    x0 = std::min(x0, gx), y0 = std::min(y0, gy), x1 = std::max(x1, gx), y1 = std::max(y1, gy);
  }
  if (ends.empty()) return;
  grow(x0, y0, x1, y1);
  // One update per cell and scan (a cell many rays cross is one miss, as OctoMap's
  // computeUpdate): hits win over misses in the same scan.
  // Marks over the scan's own bounding box only (the sensor and every end cell lie inside it).
  const int64_t bw = x1 - x0 + 1, bh = y1 - y0 + 1;
  std::vector<int8_t> mark(static_cast<size_t>(bw * bh), 0);  // 1 miss, 2 hit
  std::vector<size_t> touched;
  auto touch = [&](int64_t gx, int64_t gy, int8_t v) {
    const size_t k = static_cast<size_t>((gy - y0) * bw + (gx - x0));
    if (mark[k] == 0) touched.push_back(k);
    mark[k] = std::max(mark[k], v);
  };
  for (size_t i = 0; i < ends.size(); ++i) {
    const auto [ex, ey] = ends[i];
    if (p_.ray_tracing) {
      // Bresenham from the sensor's cell to the end cell (exclusive).
      int64_t x = sx, y = sy;
      const int64_t dx = std::abs(ex - sx), dy = -std::abs(ey - sy), stx = sx < ex ? 1 : -1, sty = sy < ey ? 1 : -1;
      int64_t err = dx + dy;
      while (!(x == ex && y == ey)) {
        touch(x, y, 1);
        const int64_t e2 = 2 * err;
        if (e2 >= dy) err += dy, x += stx;
        if (e2 <= dx) err += dx, y += sty;
      }
    }
    touch(ex, ey, hit[i] ? 2 : 1);
  }
  for (size_t k : touched) {
    const int64_t gx = x0 + static_cast<int64_t>(k % static_cast<size_t>(bw));
    const int64_t gy = y0 + static_cast<int64_t>(k / static_cast<size_t>(bw));
    update(gx, gy, mark[k] == 2 ? p_.hit_log_odds : p_.miss_log_odds);
  }
}

float OccupancyGrid::logOdds(double x, double y) const {
  const int64_t gx = index(x, p_.cell_m) - x0_, gy = index(y, p_.cell_m) - y0_;
  if (gx < 0 || gy < 0 || gx >= width_ || gy >= height_) return 0;
  return cells_[static_cast<size_t>(gy * width_ + gx)];
}

bool OccupancyGrid::known(int cx, int cy) const {
  return cx >= 0 && cy >= 0 && cx < width_ && cy < height_ && seen_[static_cast<size_t>(cy * width_ + cx)];
}

double OccupancyGrid::probability(int cx, int cy) const {
  if (!known(cx, cy)) return 0.5;
  return toProbability(cells_[static_cast<size_t>(cy * width_ + cx)]);
}

OccupancyGrid::State OccupancyGrid::state(int cx, int cy) const {
  if (!known(cx, cy)) return State::Unknown;
  // As RTAB-Map's global grid (GridGlobal/OccupancyThr 0.5): occupied above even odds (or
  // occupied_log_odds), free below.
  const float l = cells_[static_cast<size_t>(cy * width_ + cx)];
  return l > p_.occupied_log_odds ? State::Occupied : l < 0 ? State::Free : State::Uncertain;
}

OccupancyGrid::Counts OccupancyGrid::counts() const {
  Counts c;
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x) {
      const State s = state(x, y);
      if (s == State::Occupied) ++c.occupied;
      else if (s == State::Free) ++c.free;
      else if (s == State::Unknown) ++c.unknown;
    }
  return c;
}

std::vector<Eigen::Vector2d> OccupancyGrid::occupiedCells() const {
  std::vector<Eigen::Vector2d> out;
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x)
      if (state(x, y) == State::Occupied) out.emplace_back((x0_ + x + 0.5) * p_.cell_m, (y0_ + y + 0.5) * p_.cell_m);
  return out;
}

void OccupancyGrid::saveRos(const std::string& pgm_path, const std::string& yaml_path) const {
  {
    std::ofstream pgm(pgm_path, std::ios::binary);
    if (!pgm) throw core::Error(pgm_path + ": cannot write");
    pgm << "P5\n# orbis occupancy grid, " << p_.cell_m << " m cells\n" << width_ << " " << height_ << "\n255\n";
    std::vector<uint8_t> row(static_cast<size_t>(width_));
    for (int y = height_ - 1; y >= 0; --y) {  // row 0 of the image is the largest y
      for (int x = 0; x < width_; ++x) {
        const State s = state(x, y);
        row[static_cast<size_t>(x)] = s == State::Occupied ? 0 : s == State::Free ? 254 : 205;
      }
      pgm.write(reinterpret_cast<const char*>(row.data()), static_cast<std::streamsize>(row.size()));
    }
    if (!pgm) throw core::Error(pgm_path + ": write failed");
  }
  std::ofstream yaml(yaml_path);
  if (!yaml) throw core::Error(yaml_path + ": cannot write");
  const Eigen::Vector2d o = origin();
  yaml << std::setprecision(10) << "image: " << std::filesystem::path(pgm_path).filename().string() << "\nresolution: " << p_.cell_m
       << "\norigin: [" << o.x() << ", " << o.y() << ", 0.0]\nnegate: 0\noccupied_thresh: " << p_.occupied_thresh
       << "\nfree_thresh: " << p_.free_thresh << "\nmode: trinary\n";
  if (!yaml) throw core::Error(yaml_path + ": write failed");
}

void OccupancyGrid::saveMrpt(const std::string& path) const {
  mrpt::maps::COccupancyGridMap2D g;
  const Eigen::Vector2d o = origin();
  const double c = p_.cell_m;
  g.setSize(static_cast<float>(o.x()), static_cast<float>(o.x() + width_ * c), static_cast<float>(o.y()),
            static_cast<float>(o.y() + height_ * c), static_cast<float>(c), 0.5f);
  for (int y = 0; y < std::min<int>(height_, static_cast<int>(g.getSizeY())); ++y)
    for (int x = 0; x < std::min<int>(width_, static_cast<int>(g.getSizeX())); ++x)
      if (known(x, y)) g.setCell(x, y, static_cast<float>(1.0 - probability(x, y)));  // MRPT cells hold p(free)
  mrpt::io::CFileGZOutputStream f;
  if (!f.open(path)) throw core::Error(path + ": cannot write");
  auto arch = mrpt::serialization::archiveFrom(f);
  arch << g;
}

}  // namespace orbis::mapping
