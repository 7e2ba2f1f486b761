#include "orbis/sim/World.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "orbis/sim/Random.h"

namespace orbis::sim {
namespace {
// Ground textures are large so that their tiling period (size / pixels-per-metre) exceeds what
// one image sees: repeated patterns would make place recognition and matching ambiguous.
int groundSize(int tex) { return std::max(tex, 2048); }
}  // namespace

int World::addTexture(Texture t) {
  textures.push_back(std::move(t));
  return static_cast<int>(textures.size()) - 1;
}

void World::addBox(const Eigen::Vector3d& mn, const Eigen::Vector3d& mx, int side, int roof,
                   uint64_t variation, bool obstacle) {
  Random rng(variation);
  const double dx = mx.x() - mn.x(), dy = mx.y() - mn.y(), dz = mx.z() - mn.z();
  const Eigen::Vector3d up(0, 0, dz);
  auto wall = [&](const Eigen::Vector3d& o, const Eigen::Vector3d& along) {
    Quad q;
    q.origin = o;
    q.u = along;
    q.v = up;
    q.texture = side;
    q.tex_offset_m = {rng.uniform(0, 200), rng.uniform(0, 200)};
    q.albedo = static_cast<float>(rng.uniform(0.75, 1.15));
    quads.push_back(q);
  };
  wall(mn, {dx, 0, 0});
  wall({mx.x(), mn.y(), mn.z()}, {0, dy, 0});
  wall({mx.x(), mx.y(), mn.z()}, {-dx, 0, 0});
  wall({mn.x(), mx.y(), mn.z()}, {0, -dy, 0});
  Quad top;
  top.origin = {mn.x(), mn.y(), mx.z()};
  top.u = {dx, 0, 0};
  top.v = {0, dy, 0};
  top.texture = roof;
  top.tex_offset_m = {rng.uniform(0, 200), rng.uniform(0, 200)};
  top.albedo = static_cast<float>(rng.uniform(0.8, 1.1));
  quads.push_back(top);
  if (obstacle) footprints.push_back({mn.x(), mn.y(), mx.x(), mx.y()});
}

void World::addGround(double x0, double y0, double x1, double y1, double z, int texture, float albedo) {
  Quad g;
  g.origin = {x0, y0, z};
  g.u = {x1 - x0, 0, 0};
  g.v = {0, y1 - y0, 0};
  g.texture = texture;
  g.tex_offset_m = {x0, y0};  // texture anchored to world coordinates
  g.albedo = albedo;
  quads.push_back(g);
}

namespace {
/** A tree: a 0.4 m trunk `trunk_m` high under a cubic canopy of half-width `r_m` (not an
 * obstacle of the true grid: the trunk is). Draws two variations from `rng`, trunk first. */
void addTree(World& w, double x, double y, double r_m, double trunk_m, int bark, int foliage, Random& rng) {
  w.addBox({x - 0.2, y - 0.2, 0}, {x + 0.2, y + 0.2, trunk_m}, bark, bark, rng.next());
  w.addBox({x - r_m, y - r_m, trunk_m}, {x + r_m, y + r_m, trunk_m + 2 * r_m}, foliage, foliage, rng.next(), false);
}

/** The open field: grass with little contrast, objects sparse along the streets' lines. */
World makeOpenField(const CityLayout& L, uint64_t seed, int tex) {
  World w;
  Random rng(seed);
  // Coarse grass (few texels per metre: little detail at the camera's range) and a track of
  // slightly darker, finer grass along every street line.
  const int grass = w.addTexture(makeTexture(TextureKind::Grass, seed + 1, groundSize(tex), 6));
  const int track = w.addTexture(makeTexture(TextureKind::Grass, seed + 2, groundSize(tex), 10));
  const int bark = w.addTexture(makeTexture(TextureKind::Bark, seed + 3, tex, 60));
  const int foliage = w.addTexture(makeTexture(TextureKind::Foliage, seed + 4, tex, 40));
  const int wood = w.addTexture(makeTexture(TextureKind::Facade, seed + 5, tex, tex / 24.0));
  const int roof = w.addTexture(makeTexture(TextureKind::Roof, seed + 6, tex, 20));
  const double pitch = L.block_m + L.street_width_m, half = L.street_width_m / 2;
  w.min_x = -pitch;
  w.min_y = -pitch;
  w.max_x = L.blocks_x * pitch + pitch;
  w.max_y = L.blocks_y * pitch + pitch;
  w.addGround(w.min_x, w.min_y, w.max_x, w.max_y, 0.0, grass, 0.9f);
  for (int i = 0; i <= L.blocks_x; ++i)
    w.addGround(L.streetCoordinate(i) - half / 2, w.min_y, L.streetCoordinate(i) + half / 2, w.max_y, 0.005, track, 0.8f);
  for (int j = 0; j <= L.blocks_y; ++j)
    w.addGround(w.min_x, L.streetCoordinate(j) - half / 2, w.max_x, L.streetCoordinate(j) + half / 2, 0.01, track, 0.8f);
  // Along both sides of every street line, an object every 15-45 m: a tree, a post or a bale.
  auto object = [&](double x, double y) {
    const double k = rng.uniform();
    if (k < 0.45) {
      const double r = rng.uniform(1.2, 3.0), trunk = rng.uniform(1.5, 3);
      addTree(w, x, y, r, trunk, bark, foliage, rng);
    } else if (k < 0.8) {
      w.addBox({x - 0.08, y - 0.08, 0}, {x + 0.08, y + 0.08, rng.uniform(1.0, 1.6)}, bark, bark, rng.next());
    } else {
      const double s = rng.uniform(0.6, 0.9);
      w.addBox({x - s, y - s, 0}, {x + s, y + s, rng.uniform(1.0, 1.5)}, foliage, foliage, rng.next());
    }
  };
  for (int i = 0; i <= L.blocks_x; ++i)
    for (int side : {-1, 1})
      for (double y = w.min_y + rng.uniform(0, 30); y < w.max_y; y += rng.uniform(15, 45))
        object(L.streetCoordinate(i) + side * rng.uniform(half + 1, half + 8), y);
  for (int j = 0; j <= L.blocks_y; ++j)
    for (int side : {-1, 1})
      for (double x = w.min_x + rng.uniform(0, 30); x < w.max_x; x += rng.uniform(15, 45))
        object(x, L.streetCoordinate(j) + side * rng.uniform(half + 1, half + 8));
  // A few sheds inside the fields.
  for (int bx = 0; bx < L.blocks_x; ++bx)
    for (int by = 0; by < L.blocks_y; ++by) {
      if (rng.uniform() < 0.5) continue;
      const double cx = (bx + 0.5) * pitch + rng.uniform(-10, 10), cy = (by + 0.5) * pitch + rng.uniform(-10, 10);
      const double sx = rng.uniform(5, 12), sy = rng.uniform(5, 12);
      w.addBox({cx - sx / 2, cy - sy / 2, 0}, {cx + sx / 2, cy + sy / 2, rng.uniform(3, 6)}, wood, roof, rng.next());
    }
  return w;
}
}  // namespace

World makeCityWorld(const CityLayout& L, uint64_t seed, int tex) {
  if (L.style == "open_field") return makeOpenField(L, seed, tex);
  World w;
  Random city_rng(seed);
  const int asphalt = w.addTexture(makeTexture(TextureKind::Asphalt, seed + 1, groundSize(tex), 80));
  const int roof = w.addTexture(makeTexture(TextureKind::Roof, seed + 2, tex, 20));
  std::vector<int> facades;
  for (int i = 0; i < L.facade_textures; ++i) facades.push_back(w.addTexture(makeTexture(TextureKind::Facade, seed + 10 + i, tex, tex / 24.0)));
  const bool market = L.style == "market";
  // Market stalls: their own textures (wares, awnings), many of them.
  std::vector<int> wares;
  if (market) {
    for (int i = 0; i < 6; ++i) wares.push_back(w.addTexture(makeTexture(TextureKind::Facade, seed + 40 + i, tex, tex / 8.0)));
    wares.push_back(w.addTexture(makeTexture(TextureKind::Foliage, seed + 50, tex, 40)));
    wares.push_back(w.addTexture(makeTexture(TextureKind::Crops, seed + 51, tex, 30)));
  }
  const double pitch = L.block_m + L.street_width_m;
  const double half = L.street_width_m / 2;
  w.min_x = -pitch;
  w.min_y = -pitch;
  w.max_x = L.blocks_x * pitch + pitch;
  w.max_y = L.blocks_y * pitch + pitch;
  w.addGround(w.min_x, w.min_y, w.max_x, w.max_y, 0.0, asphalt);
  // Blocks lie between street centre lines i and i+1; each block is split into buildings along
  // its sides so that facades vary in height and texture.
  for (int bx = -1; bx <= L.blocks_x; ++bx)
    for (int by = -1; by <= L.blocks_y; ++by) {
      // A repeating city draws every block from the same stream: identical blocks.
      Random repeat(seed + 99);
      Random& rng = L.repeated_blocks ? repeat : city_rng;
      const double x0 = bx * pitch + half + L.sidewalk_m, x1 = (bx + 1) * pitch - half - L.sidewalk_m;
      const double y0 = by * pitch + half + L.sidewalk_m, y1 = (by + 1) * pitch - half - L.sidewalk_m;
      const int nx = rng.uniformInt(2, 3), ny = rng.uniformInt(2, 3);
      for (int i = 0; i < nx; ++i)
        for (int j = 0; j < ny; ++j) {
          const double ax = x0 + (x1 - x0) * i / nx, bxx = x0 + (x1 - x0) * (i + 1) / nx;
          const double ay = y0 + (y1 - y0) * j / ny, byy = y0 + (y1 - y0) * (j + 1) / ny;
          const double h = rng.uniform(L.building_height_min_m, L.building_height_max_m);
          const double setback = rng.uniform(0, 1.5);
          Eigen::Vector3d mn(ax + (i == 0 ? setback : 0), ay + (j == 0 ? setback : 0), 0);
          Eigen::Vector3d mx(bxx - (i == nx - 1 ? setback : 0), byy - (j == ny - 1 ? setback : 0), h);
          w.addBox(mn, mx, facades[rng.uniformInt(0, static_cast<int>(facades.size()) - 1)], roof, rng.next());
        }
      if (!market) continue;
      // Rows of stalls on the sidewalks of the block's four sides, 1.2 m deep, 1.5-3 m wide,
      // 0.9-2.4 m high, with gaps of 0.3-1.2 m.
      const double d = std::min(1.2, L.sidewalk_m);
      auto row = [&](bool along_x, double fixed, double from, double to, double out) {
        for (double a = from + rng.uniform(0, 1); a < to - 1.5;) {
          const double wdt = std::min(rng.uniform(1.5, 3.0), to - a), h = rng.uniform(0.9, 2.4);
          const double c0 = out > 0 ? fixed : fixed - d, c1 = out > 0 ? fixed + d : fixed;
          const Eigen::Vector3d mn = along_x ? Eigen::Vector3d(a, c0, 0) : Eigen::Vector3d(c0, a, 0);
          const Eigen::Vector3d mx = along_x ? Eigen::Vector3d(a + wdt, c1, h) : Eigen::Vector3d(c1, a + wdt, h);
          const int t = wares[static_cast<size_t>(rng.uniformInt(0, static_cast<int>(wares.size()) - 1))];
          w.addBox(mn, mx, t, t, rng.next());
          a += wdt + rng.uniform(0.3, 1.2);
        }
      };
      // The sidewalk lies between the street's edge (x0 - sidewalk) and the buildings (x0).
      row(true, y0 - L.sidewalk_m, x0, x1, +1);  // south side, stalls against the street edge
      row(true, y1 + L.sidewalk_m, x0, x1, -1);
      row(false, x0 - L.sidewalk_m, y0, y1, +1);
      row(false, x1 + L.sidewalk_m, y0, y1, -1);
    }
  return w;
}

World makeUavWorld(const FieldLayout& L, uint64_t seed, int tex) {
  World w;
  Random rng(seed);
  const int grass = w.addTexture(makeTexture(L.crops ? TextureKind::Crops : TextureKind::Grass, seed + 1, groundSize(tex), L.texels_per_m));
  const int soil = w.addTexture(makeTexture(L.crops ? TextureKind::Crops : TextureKind::Asphalt, seed + 2, groundSize(tex),
                                            L.texels_per_m * 14 / 12));
  const int roof = w.addTexture(makeTexture(TextureKind::Roof, seed + 3, tex, 25));
  const int facade = w.addTexture(makeTexture(TextureKind::Facade, seed + 4, tex, tex / 24.0));
  const int foliage = w.addTexture(makeTexture(TextureKind::Foliage, seed + 5, tex, 40));
  const int bark = w.addTexture(makeTexture(TextureKind::Bark, seed + 6, tex, 60));
  w.min_x = -L.size_x_m / 2;
  w.max_x = L.size_x_m / 2;
  w.min_y = -L.size_y_m / 2;
  w.max_y = L.size_y_m / 2;
  // Fields: a patchwork of ground rectangles with different textures and albedo.
  const double field = 50;
  for (double x = w.min_x; x < w.max_x; x += field)
    for (double y = w.min_y; y < w.max_y; y += field)
    {
      w.addGround(x, y, std::min(x + field, w.max_x), std::min(y + field, w.max_y), 0.0,
                  rng.uniform() < 0.6 ? grass : soil, static_cast<float>(rng.uniform(0.7, 1.2)));
      w.quads.back().tex_offset_m = {rng.uniform(0, 170), rng.uniform(0, 170)};  // a different patch each
    }
  for (int i = 0; i < L.buildings; ++i) {
    const double cx = rng.uniform(w.min_x + 20, w.max_x - 20), cy = rng.uniform(w.min_y + 20, w.max_y - 20);
    const double sx = rng.uniform(8, 25), sy = rng.uniform(8, 25), h = rng.uniform(4, 12);
    w.addBox({cx - sx / 2, cy - sy / 2, 0}, {cx + sx / 2, cy + sy / 2, h}, facade, roof, rng.next());
  }
  for (int i = 0; i < L.trees; ++i) {
    const double cx = rng.uniform(w.min_x + 5, w.max_x - 5), cy = rng.uniform(w.min_y + 5, w.max_y - 5);
    const double r = rng.uniform(1.5, 3.5), trunk = rng.uniform(1.5, 3);
    addTree(w, cx, cy, r, trunk, bark, foliage, rng);
  }
  return w;
}

World makeOrchardWorld(const OrchardLayout& L, uint64_t seed, int tex) {
  World w;
  Random rng(seed);
  const int grass = w.addTexture(makeTexture(TextureKind::Grass, seed + 1, groundSize(tex), 60));
  const int bark = w.addTexture(makeTexture(TextureKind::Bark, seed + 2, tex, 80));
  const int foliage = w.addTexture(makeTexture(TextureKind::Foliage, seed + 3, tex, 50));
  const double margin = 25;
  w.min_x = -margin;
  w.max_x = L.row_length_m + margin;
  w.min_y = -margin;
  w.max_y = (L.rows - 1) * L.row_spacing_m + margin;
  w.addGround(w.min_x, w.min_y, w.max_x, w.max_y, 0.0, grass);
  for (int r = 0; r < L.rows; ++r) {
    const double y = r * L.row_spacing_m;
    for (double x = 0; x <= L.row_length_m + 1e-9; x += L.tree_spacing_m) {
      const double jx = rng.uniform(-0.15, 0.15), jy = rng.uniform(-0.15, 0.15);
      const double t = rng.uniform(0.12, 0.2);
      w.addBox({x + jx - t, y + jy - t, 0}, {x + jx + t, y + jy + t, L.trunk_height_m + 0.3}, bark, bark, rng.next());
      const double cw = L.canopy_width_m * rng.uniform(0.8, 1.1) / 2;
      w.addBox({x + jx - cw, y + jy - cw, L.trunk_height_m},
               {x + jx + cw, y + jy + cw, L.trunk_height_m + L.canopy_height_m * rng.uniform(0.85, 1.1)}, foliage,
               foliage, rng.next(), false);
    }
  }
  // Hedges at the far ends give the headland turns something to see.
  w.addBox({w.min_x + 2, w.min_y + 2, 0}, {w.max_x - 2, w.min_y + 3, 2.5}, foliage, foliage, rng.next());
  w.addBox({w.min_x + 2, w.max_y - 3, 0}, {w.max_x - 2, w.max_y - 2, 2.5}, foliage, foliage, rng.next());
  return w;
}

namespace {
double distanceToPolyline(const std::vector<Eigen::Vector2d>& line, const Eigen::Vector2d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i + 1 < line.size(); ++i) {
    const Eigen::Vector2d d = line[i + 1] - line[i];
    const double a = std::clamp((p - line[i]).dot(d) / std::max(d.squaredNorm(), 1e-12), 0.0, 1.0);
    best = std::min(best, (p - line[i] - a * d).norm());
  }
  return best;
}
}  // namespace

std::vector<Eigen::Vector2d> highwayCentreLine(const HighwayLayout& L, uint64_t seed) {
  Random rng(seed + 7);
  std::vector<Eigen::Vector2d> line{{0, 0}};
  double heading = 0, length = 0;
  // Long straights with gentle bends; 200 m more than asked so that the route never reaches the end
  // of the world.
  while (length < L.length_m + 200) {
    const double straight = rng.uniform(250, 600);
    line.push_back(line.back() + straight * Eigen::Vector2d(std::cos(heading), std::sin(heading)));
    length += straight;
    heading += rng.uniform(-L.max_bend_deg, L.max_bend_deg) * M_PI / 180;
  }
  // Round every corner with an arc tangent to both straights (at most half of each), sampled
  // every ~5 m, so that the road surface, its posts and the route all follow the same curve.
  std::vector<Eigen::Vector2d> round{line.front()};
  // Arcs that take all of a straight meet end to start: no zero-length segment (the road and
  // the route divide by segment lengths).
  auto push = [&](const Eigen::Vector2d& p) {
    if ((p - round.back()).norm() > 1e-6) round.push_back(p);
  };
  for (size_t i = 1; i + 1 < line.size(); ++i) {
    const Eigen::Vector2d din = (line[i] - line[i - 1]).normalized(), dout = (line[i + 1] - line[i]).normalized();
    const double angle = std::atan2(din.x() * dout.y() - din.y() * dout.x(), din.dot(dout));
    const double tangent = std::min({L.bend_radius_m * std::tan(std::abs(angle) / 2), 0.5 * (line[i] - line[i - 1]).norm(),
                                     0.5 * (line[i + 1] - line[i]).norm()});
    if (std::abs(angle) < 1e-6 || tangent < 1e-3) {
      push(line[i]);
      continue;
    }
    const double r = tangent / std::tan(std::abs(angle) / 2);
    const Eigen::Vector2d a = line[i] - tangent * din, left(-din.y(), din.x());
    const double turn = angle > 0 ? 1.0 : -1.0;
    const Eigen::Vector2d centre = a + turn * r * left;
    const double a0 = std::atan2(a.y() - centre.y(), a.x() - centre.x());
    const int steps = std::max(2, static_cast<int>(std::ceil(r * std::abs(angle) / 5.0)));
    for (int k = 0; k <= steps; ++k) {
      const double phi = a0 + turn * std::abs(angle) * k / steps;
      push(centre + r * Eigen::Vector2d(std::cos(phi), std::sin(phi)));
    }
  }
  push(line.back());
  return round;
}

World makeHighwayWorld(const HighwayLayout& L, uint64_t seed, int tex) {
  World w;
  Random rng(seed);
  const int grass = w.addTexture(makeTexture(TextureKind::Grass, seed + 1, groundSize(tex), 40));
  const int asphalt = w.addTexture(makeTexture(TextureKind::Asphalt, seed + 2, groundSize(tex), 60));
  const int roof = w.addTexture(makeTexture(TextureKind::Roof, seed + 3, tex, 20));
  const int facade = w.addTexture(makeTexture(TextureKind::Facade, seed + 4, tex, tex / 24.0));
  const int foliage = w.addTexture(makeTexture(TextureKind::Foliage, seed + 5, tex, 40));
  const int bark = w.addTexture(makeTexture(TextureKind::Bark, seed + 6, tex, 60));
  const int hill = w.addTexture(makeTexture(TextureKind::Foliage, seed + 7, tex, 6));
  const auto line = highwayCentreLine(L, seed);
  const double margin = 500;
  w.min_x = w.min_y = std::numeric_limits<double>::infinity();
  w.max_x = w.max_y = -std::numeric_limits<double>::infinity();
  for (const auto& p : line) {
    w.min_x = std::min(w.min_x, p.x() - margin), w.max_x = std::max(w.max_x, p.x() + margin);
    w.min_y = std::min(w.min_y, p.y() - margin), w.max_y = std::max(w.max_y, p.y() + margin);
  }
  w.addGround(w.min_x, w.min_y, w.max_x, w.max_y, 0.0, grass);
  const double half = L.road_width_m / 2;
  double s0 = 0;
  for (size_t i = 0; i + 1 < line.size(); ++i) {
    const Eigen::Vector2d d = (line[i + 1] - line[i]).normalized(), n(-d.y(), d.x());
    const double len = (line[i + 1] - line[i]).norm();
    // The road surface a few centimetres above the fields; overlapping at the bends.
    Quad road;
    const Eigen::Vector2d o = line[i] - half * n - half * d;
    road.origin = {o.x(), o.y(), 0.03};
    road.u = Eigen::Vector3d(d.x(), d.y(), 0) * (len + 2 * half);
    road.v = Eigen::Vector3d(n.x(), n.y(), 0) * L.road_width_m;
    road.texture = asphalt;
    road.tex_offset_m = {s0, 0};
    w.quads.push_back(road);
    // Posts on both road edges.
    for (double s = std::fmod(L.post_spacing_m - std::fmod(s0, L.post_spacing_m), L.post_spacing_m); s < len; s += L.post_spacing_m)
      for (double side : {-1.0, 1.0}) {
        const Eigen::Vector2d c = line[i] + s * d + side * (half + 1.0) * n;
        w.addBox({c.x() - 0.07, c.y() - 0.07, 0}, {c.x() + 0.07, c.y() + 0.07, 1.1}, facade, facade, rng.next());
      }
    s0 += len;
  }
  // Scatter objects by their distance band from the road, refusing any that would stand on it
  // (the road bends, so a point beside one straight can lie on the next).
  auto scatter = [&](double per_km, double near_m, double far_m, const std::function<void(const Eigen::Vector2d&)>& place) {
    const int count = static_cast<int>(std::lround(per_km * s0 / 1000));
    for (int k = 0, tries = 0; k < count && tries < 50 * count; ++tries) {
      const double s = rng.uniform(0, s0);
      double acc = 0;
      size_t i = 0;
      while (i + 2 < line.size() && acc + (line[i + 1] - line[i]).norm() < s) acc += (line[i + 1] - line[i]).norm(), ++i;
      const Eigen::Vector2d d = (line[i + 1] - line[i]).normalized(), n(-d.y(), d.x());
      const double side = rng.uniform() < 0.5 ? -1.0 : 1.0;
      const Eigen::Vector2d c = line[i] + (s - acc) * d + side * (half + rng.uniform(near_m, far_m)) * n;
      if (distanceToPolyline(line, c) < half + near_m) continue;
      place(c);
      ++k;
    }
  };
  scatter(L.trees_per_km, 8, 30, [&](const Eigen::Vector2d& c) {
    const double r = rng.uniform(1.5, 3.5), trunk = rng.uniform(1.5, 3);
    addTree(w, c.x(), c.y(), r, trunk, bark, foliage, rng);
  });
  scatter(L.buildings_per_km, 50, 300, [&](const Eigen::Vector2d& c) {
    const double sx = rng.uniform(10, 40), sy = rng.uniform(10, 40), h = rng.uniform(8, 25);
    w.addBox({c.x() - sx / 2, c.y() - sy / 2, 0}, {c.x() + sx / 2, c.y() + sy / 2, h}, facade, roof, rng.next());
  });
  scatter(L.hills_per_km, 150, 450, [&](const Eigen::Vector2d& c) {
    const double sx = rng.uniform(80, 200), sy = rng.uniform(80, 200), h = rng.uniform(20, 60);
    w.addBox({c.x() - sx / 2, c.y() - sy / 2, 0}, {c.x() + sx / 2, c.y() + sy / 2, h}, hill, hill, rng.next(), false);
  });
  return w;
}

double World::distanceToSurface(const Eigen::Vector3d& p) const {
  double best = std::numeric_limits<double>::infinity();
  for (const Quad& q : quads) {
    const Eigen::Vector3d d = p - q.origin;
    const double uu = q.u.squaredNorm(), vv = q.v.squaredNorm();
    if (uu <= 0 || vv <= 0) continue;
    const double a = std::clamp(d.dot(q.u) / uu, 0.0, 1.0), b = std::clamp(d.dot(q.v) / vv, 0.0, 1.0);
    best = std::min(best, (d - a * q.u - b * q.v).norm());
  }
  return best;
}

}  // namespace orbis::sim
