#include <gtest/gtest.h>

#include <mrpt/io/CFileGZInputStream.h>
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/serialization/CArchive.h>

#include <filesystem>
#include <fstream>

#include "orbis/mapping/Grid.h"

using namespace orbis::mapping;
namespace fs = std::filesystem;

namespace {
/** Sensor at the origin; a wall of obstacle points at x = 5 for y in [-1, 1]; ground points on the
 * floor up to x = 4. */
OccupancyGrid wallScene(GridParams p = {}) {
  OccupancyGrid g(p);
  std::vector<Eigen::Vector3f> pts;
  std::vector<bool> hit;
  for (float y = -1.0f; y <= 1.0f; y += 0.02f) {
    pts.emplace_back(5.02f, y, 0.5f);
    hit.push_back(true);
  }
  for (float x = 0.5f; x <= 4.0f; x += 0.05f) {
    pts.emplace_back(x, 0.0f, 0.0f);
    hit.push_back(false);
  }
  for (int scan = 0; scan < 3; ++scan) g.insert(Eigen::Vector3d(0, 0, 1.5), pts, hit);
  return g;
}
int cellOf(double v, double origin, double cell) { return static_cast<int>(std::floor((v - origin) / cell)); }
}  // namespace

TEST(Grid, RayTracingClearsTheSpaceBeforeAWallAndNotBehindIt) {
  const OccupancyGrid g = wallScene();
  const Eigen::Vector2d o = g.origin();
  const double c = g.cellSize();
  auto state = [&](double x, double y) { return g.state(cellOf(x, o.x(), c), cellOf(y, o.y(), c)); };
  EXPECT_EQ(state(5.02, 0.0), OccupancyGrid::State::Occupied);
  EXPECT_EQ(state(5.02, 0.8), OccupancyGrid::State::Occupied);
  EXPECT_EQ(state(2.5, 0.0), OccupancyGrid::State::Free);     // on the rays (and a ground point)
  EXPECT_EQ(state(4.5, 0.5), OccupancyGrid::State::Free);     // on a ray to the wall only
  EXPECT_EQ(state(6.0, 0.0), OccupancyGrid::State::Unknown);  // behind the wall
  EXPECT_EQ(state(2.0, 3.0), OccupancyGrid::State::Unknown);  // outside the field of view
  const auto n = g.counts();
  EXPECT_GT(n.occupied, 35u);
  EXPECT_GT(n.free, 1000u);
  for (const auto& xy : g.occupiedCells()) EXPECT_NEAR(xy.x(), 5.025, 0.05);
}

TEST(Grid, WithoutRayTracingOnlyTheEndCellsChange) {
  GridParams p;
  p.ray_tracing = false;
  const OccupancyGrid g = wallScene(p);
  const double c = g.cellSize();
  EXPECT_EQ(g.state(cellOf(4.5, g.origin().x(), c), cellOf(0.5, g.origin().y(), c)), OccupancyGrid::State::Unknown);
}

TEST(Grid, RosAndMrptFilesReadBackWithTheSameCells) {
  const OccupancyGrid g = wallScene();
  const fs::path dir = fs::temp_directory_path() / "orbis_grid_test";
  fs::create_directories(dir);
  const std::string pgm = (dir / "grid.pgm").string(), yaml = (dir / "grid.yaml").string(), gm = (dir / "grid.gridmap").string();
  g.saveRos(pgm, yaml);
  g.saveMrpt(gm);
  // map_server YAML + PGM, through MRPT's own loader.
  mrpt::maps::COccupancyGridMap2D ros;
  ASSERT_TRUE(ros.loadFromROSMapServerYAML(yaml));
  EXPECT_NEAR(ros.getResolution(), g.cellSize(), 1e-6);
  EXPECT_EQ(static_cast<int>(ros.getSizeX()), g.width());
  EXPECT_EQ(static_cast<int>(ros.getSizeY()), g.height());
  EXPECT_LT(ros.getPos(5.02f, 0.0f), 0.2f);  // p(free): occupied
  EXPECT_GT(ros.getPos(2.5f, 0.0f), 0.8f);   // free
  EXPECT_NEAR(ros.getPos(6.0f, 0.0f), 0.5f, 0.1f);
  // The .gridmap (MRPT serialisation, gzip).
  mrpt::maps::COccupancyGridMap2D m;
  {
    mrpt::io::CFileGZInputStream f(gm);
    auto arch = mrpt::serialization::archiveFrom(f);
    arch >> m;
  }
  EXPECT_EQ(static_cast<int>(m.getSizeX()), g.width());
  EXPECT_LT(m.getPos(5.02f, 0.0f), 0.2f);
  EXPECT_GT(m.getPos(2.5f, 0.0f), 0.7f);  // three misses: p(free) = 1 - 1 / (1 + e^1.2)
  fs::remove_all(dir);
}

TEST(Grid, UnwritablePathsNameTheFile) {
  const OccupancyGrid g = wallScene();
  try {
    g.saveRos("/nonexistent/dir/grid.pgm", "/nonexistent/dir/grid.yaml");
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/grid.pgm"), std::string::npos);
  }
}
