/** \file Texture.h
 * Procedural grey-level textures with a mip pyramid, generated from a seed, rich in corners
 * and blobs at several scales so that FAST/ORB behave as on real facades, asphalt or foliage.
 */
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace orbis::sim {

enum class TextureKind { Facade, Asphalt, Grass, Roof, Bark, Foliage, Checkerboard, Flat, Crops };

struct Texture {
  std::vector<cv::Mat> levels;  ///< CV_32F in [0, 1]; level 0 is full resolution
  double pixels_per_m = 50;     ///< texels per metre at level 0
  bool wrap = true;             ///< tile outside [0, size)

  /** Bilinear sample at level-0 texel coordinates (s, t) with `texels_per_pixel` footprint. */
  float sample(double s, double t, double texels_per_pixel) const;
};

/** Generates a texture of `size_px` square (power of two) for `kind`. */
Texture makeTexture(TextureKind kind, uint64_t seed, int size_px, double pixels_per_m);

/** A checkerboard of `squares` x `squares` squares of `square_m` metres, no wrap (tests). */
Texture makeCheckerboard(int squares, double square_m, int pixels_per_square);

}  // namespace orbis::sim
