/** \file World.h
 * Textured planar geometry generated from a seed: street canyons (car), terrain with buildings
 * and trees seen from above (UAV), rows of trees on textured ground (orchard). Coordinates are
 * a local ENU frame (x east, y north, z up, metres) anchored at the configured geo-origin.
 */
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "orbis/sim/Texture.h"

namespace orbis::sim {

/** A parallelogram: corners origin, origin+u, origin+u+v, origin+v. Texture coordinates run
 * along u and v in metres from `tex_offset_m`. Rendered from both sides. */
struct Quad {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::UnitX(), v = Eigen::Vector3d::UnitY();
  int texture = 0;
  Eigen::Vector2d tex_offset_m = Eigen::Vector2d::Zero();
  float albedo = 1.0f;
};

/** An axis-aligned obstacle footprint (x0, y0, x1, y1) for the true occupancy grid. */
struct Footprint {
  double x0, y0, x1, y1;
};

struct World {
  std::vector<Texture> textures;
  std::vector<Quad> quads;
  std::vector<Footprint> footprints;
  double min_x = 0, min_y = 0, max_x = 0, max_y = 0;  ///< extent of the generated area

  int addTexture(Texture t);
  /** Box of `min`..`max` with facade texture on the sides and `roof_texture` on top. */
  void addBox(const Eigen::Vector3d& min, const Eigen::Vector3d& max, int side_texture,
              int roof_texture, uint64_t variation, bool obstacle = true);
  /** Distance from `p` to the nearest quad (rectangles: projection clamped to the edges);
   * +inf for an empty world. */
  double distanceToSurface(const Eigen::Vector3d& p) const;
  /** Horizontal rectangle at height z (ground, fields). */
  void addGround(double x0, double y0, double x1, double y1, double z, int texture, float albedo = 1.0f);
};

struct CityLayout {
  int blocks_x = 4, blocks_y = 4;
  double block_m = 60, street_width_m = 14;
  double building_height_min_m = 6, building_height_max_m = 24;
  double sidewalk_m = 2.0;
  int facade_textures = 8;      ///< distinct facade textures
  bool repeated_blocks = false;  ///< every block built alike (layout, heights, textures): a city that repeats
  /** "city": blocks of buildings; "market": the blocks' buildings behind rows of stalls on every
   * sidewalk (small boxes of many textures, close to the street: dense, cluttered views);
   * "open_field": no buildings, grass with little contrast, and only sparse trees, posts, bales
   * and a few sheds along the streets' lines (the streets are tracks across the field). */
  std::string style = "city";
  /** Centre line of street i (0..blocks) along x (vertical streets) or y. */
  double streetCoordinate(int i) const { return i * (block_m + street_width_m); }
};

World makeCityWorld(const CityLayout& layout, uint64_t seed, int texture_size_px);

struct FieldLayout {
  double size_x_m = 400, size_y_m = 300;
  int buildings = 12;
  int trees = 120;
  double texels_per_m = 12;  ///< of the field textures
  bool crops = false;        ///< farmland texture (TextureKind::Crops) instead of grass and soil
};
World makeUavWorld(const FieldLayout& layout, uint64_t seed, int texture_size_px);

struct OrchardLayout {
  int rows = 6;
  double row_spacing_m = 5.0, tree_spacing_m = 3.0, row_length_m = 90;
  double trunk_height_m = 1.0, canopy_height_m = 2.5, canopy_width_m = 2.4;
};
World makeOrchardWorld(const OrchardLayout& layout, uint64_t seed, int texture_size_px);

/** An open road through fields (the far-feature case of KITTI's highway drives): near the road
 * only posts every `post_spacing_m` and a few trees; buildings at 50-300 m and hills at 150-450 m
 * carry most of the texture. The road is a polyline of long straights with gentle bends. */
struct HighwayLayout {
  double length_m = 1500;
  double road_width_m = 11;
  double post_spacing_m = 50;
  double trees_per_km = 30;      ///< 8-30 m from the road edge
  double buildings_per_km = 12;  ///< 50-300 m from the road
  double hills_per_km = 8;       ///< 150-450 m from the road
  double max_bend_deg = 20;      ///< heading change between straights
  double bend_radius_m = 400;    ///< the bends are arcs of this radius
};
/** The road's centre line (the route follows it), its bends already rounded (sampled every few
 * metres); the same seed gives the same road as makeHighwayWorld. */
std::vector<Eigen::Vector2d> highwayCentreLine(const HighwayLayout& layout, uint64_t seed);
World makeHighwayWorld(const HighwayLayout& layout, uint64_t seed, int texture_size_px);

}  // namespace orbis::sim
