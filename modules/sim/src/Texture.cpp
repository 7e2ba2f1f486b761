#include "orbis/sim/Texture.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "orbis/sim/Random.h"

namespace orbis::sim {
namespace {

/** Smooth value noise: random grid of `cells` per side, upsampled with cubic interpolation. */
cv::Mat valueNoise(Random& rng, int size, int cells) {
  cv::Mat grid(cells, cells, CV_32F);
  for (int r = 0; r < cells; ++r)
    for (int c = 0; c < cells; ++c) grid.at<float>(r, c) = static_cast<float>(rng.uniform());
  // Tile so that the texture wraps seamlessly: pad with wrapped copies before resizing.
  cv::Mat padded;
  cv::copyMakeBorder(grid, padded, 2, 2, 2, 2, cv::BORDER_WRAP);
  cv::Mat big;
  const double scale = static_cast<double>(size) / cells;
  cv::resize(padded, big, cv::Size(), scale, scale, cv::INTER_CUBIC);
  const int off = static_cast<int>(std::lround(2 * scale));
  return big(cv::Rect(off, off, size, size)).clone();
}

cv::Mat octaves(Random& rng, int size, int first_cells, int count, double persistence) {
  cv::Mat sum = cv::Mat::zeros(size, size, CV_32F);
  double amp = 1, total = 0;
  int cells = first_cells;
  for (int i = 0; i < count && cells <= size; ++i) {
    sum += valueNoise(rng, size, cells) * amp;
    total += amp;
    amp *= persistence;
    cells *= 2;
  }
  return sum / total;
}

void blobs(cv::Mat& img, Random& rng, int count, double min_r, double max_r, float lo, float hi) {
  for (int i = 0; i < count; ++i) {
    const cv::Point c(rng.uniformInt(0, img.cols - 1), rng.uniformInt(0, img.rows - 1));
    const cv::Size axes(static_cast<int>(rng.uniform(min_r, max_r)), static_cast<int>(rng.uniform(min_r, max_r)));
    cv::ellipse(img, c, axes, rng.uniform(0, 180), 0, 360, cv::Scalar(rng.uniform(lo, hi)), cv::FILLED,
                cv::LINE_AA);
  }
}

void rectangles(cv::Mat& img, Random& rng, int count, int min_s, int max_s, float lo, float hi) {
  for (int i = 0; i < count; ++i) {
    const int x = rng.uniformInt(0, img.cols - 1), y = rng.uniformInt(0, img.rows - 1);
    const int w = rng.uniformInt(min_s, max_s), h = rng.uniformInt(min_s, max_s);
    cv::rectangle(img, cv::Rect(x, y, w, h), cv::Scalar(rng.uniform(lo, hi)), cv::FILLED, cv::LINE_AA);
  }
}

cv::Mat facade(Random& rng, int size, double ppm) {
  cv::Mat img = octaves(rng, size, 4, 6, 0.55) * 0.35 + 0.35 + rng.uniform(-0.1, 0.15);
  blobs(img, rng, size / 8, 2, size / 40.0 + 3, 0.2f, 0.8f);  // stains and plaster patches
  // Windows: a grid of ~1.2 x 1.5 m openings every ~3 m, with frames, sills and panes.
  const double floor_m = rng.uniform(2.8, 3.6), bay_m = rng.uniform(2.5, 4.0);
  const int floor_px = static_cast<int>(floor_m * ppm), bay_px = static_cast<int>(bay_m * ppm);
  const int ww = static_cast<int>(rng.uniform(0.9, 1.6) * ppm), wh = static_cast<int>(rng.uniform(1.2, 1.8) * ppm);
  for (int y = floor_px / 4; y + wh < size; y += floor_px)
    for (int x = bay_px / 4; x + ww < size; x += bay_px) {
      if (rng.uniform() < 0.08) continue;  // a blank bay now and then
      const float glass = static_cast<float>(rng.uniform() < 0.15 ? rng.uniform(0.75, 0.95) : rng.uniform(0.05, 0.3));
      cv::rectangle(img, cv::Rect(x - 4, y - 4, ww + 8, wh + 8), cv::Scalar(rng.uniform(0.6, 0.95)), cv::FILLED);
      cv::rectangle(img, cv::Rect(x, y, ww, wh), cv::Scalar(glass), cv::FILLED);
      cv::line(img, cv::Point(x + ww / 2, y), cv::Point(x + ww / 2, y + wh), cv::Scalar(0.7), 2);
      if (rng.uniform() < 0.5) cv::line(img, cv::Point(x, y + wh / 3), cv::Point(x + ww, y + wh / 3), cv::Scalar(0.7), 2);
      cv::rectangle(img, cv::Rect(x - 6, y + wh + 2, ww + 12, 6), cv::Scalar(rng.uniform(0.5, 0.9)), cv::FILLED);
    }
  rectangles(img, rng, size / 32, 4, size / 20, 0.1f, 0.9f);  // signs, posters, pipes
  return img;
}

cv::Mat asphalt(Random& rng, int size) {
  cv::Mat img = octaves(rng, size, 8, 6, 0.6) * 0.3 + 0.25;
  blobs(img, rng, size * 2, 1, 4, 0.05f, 0.7f);  // gravel
  blobs(img, rng, size / 16, 6, std::min(size / 12.0, 40.0), 0.15f, 0.45f);  // patches and stains
  for (int i = 0; i < size / 64; ++i) {  // cracks
    cv::Point p(rng.uniformInt(0, size - 1), rng.uniformInt(0, size - 1));
    for (int k = 0; k < 12; ++k) {
      cv::Point q = p + cv::Point(rng.uniformInt(-20, 20), rng.uniformInt(-20, 20));
      cv::line(img, p, q, cv::Scalar(0.08), 1, cv::LINE_AA);
      p = q;
    }
  }
  return img;
}

cv::Mat organic(Random& rng, int size, double base, double contrast, int blob_count, double blob_r) {
  cv::Mat img = octaves(rng, size, 8, 7, 0.65) * contrast + base;
  blobs(img, rng, blob_count, 1, blob_r, static_cast<float>(base - contrast), static_cast<float>(base + contrast));
  // Mid-size clumps (bushes, stones, leaf clusters): corners at the scales FAST sees.
  blobs(img, rng, size / 3, 2, 9, static_cast<float>(base - 1.5 * contrast), static_cast<float>(base + 1.5 * contrast));
  return img;
}

/** Farmland seen from above: cover density varying at every scale from tens of metres to a few
 * texels (nearly flat noise spectrum, as aerial photos of fields have), wheel tracks, bare or
 * wet patches, and clumps (stones, weeds, bushes). */
cv::Mat crops(Random& rng, int size) {
  // Octave sums average out: stretched back to aerial-photo contrast (std ~0.2), fine octaves
  // nearly as strong as coarse ones.
  cv::Mat img = (octaves(rng, size, 6, 9, 0.9) - 0.5) * 2.2 + 0.45;
  blobs(img, rng, size / 24, 5, 40, 0.15f, 0.65f);  // bare, wet or weedy patches
  for (int i = 0; i < size / 96; ++i) {  // wheel tracks: gently curving dark lines
    cv::Point2d p(rng.uniform(0, size), rng.uniform(0, size));
    double heading = rng.uniform(0, 2 * M_PI);
    const float shade = static_cast<float>(rng.uniform(0.1, 0.3));
    const int width = rng.uniformInt(1, 2);
    for (int k = 0; k < 40; ++k) {
      heading += rng.uniform(-0.08, 0.08);
      const cv::Point2d q = p + 12.0 * cv::Point2d(std::cos(heading), std::sin(heading));
      cv::line(img, p, q, cv::Scalar(shade), width, cv::LINE_AA);
      p = q;
    }
  }
  blobs(img, rng, size * 2, 1, 3, 0.05f, 0.85f);  // clumps, stones, weeds
  return img;
}

std::vector<cv::Mat> pyramid(const cv::Mat& base) {
  std::vector<cv::Mat> levels{base};
  while (levels.back().cols > 4) {
    cv::Mat next;
    cv::resize(levels.back(), next, cv::Size(levels.back().cols / 2, levels.back().rows / 2), 0, 0, cv::INTER_AREA);
    levels.push_back(next);
  }
  return levels;
}

inline float fetch(const cv::Mat& m, int x, int y, bool wrap) {
  if (wrap) {
    x %= m.cols;
    y %= m.rows;
    if (x < 0) x += m.cols;
    if (y < 0) y += m.rows;
  } else {
    x = std::clamp(x, 0, m.cols - 1);
    y = std::clamp(y, 0, m.rows - 1);
  }
  return m.at<float>(y, x);
}
}  // namespace

float Texture::sample(double s, double t, double texels_per_pixel) const {
  int level = 0;
  if (texels_per_pixel > 1.0) level = std::min<int>(static_cast<int>(std::log2(texels_per_pixel)), static_cast<int>(levels.size()) - 1);
  const cv::Mat& m = levels[level];
  const double scale = 1.0 / (1 << level);
  // Texel centres at integer + 0.5.
  const double x = s * scale - 0.5, y = t * scale - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
  const float ax = static_cast<float>(x - fx), ay = static_cast<float>(y - fy);
  const float a = fetch(m, x0, y0, wrap), b = fetch(m, x0 + 1, y0, wrap);
  const float c = fetch(m, x0, y0 + 1, wrap), d = fetch(m, x0 + 1, y0 + 1, wrap);
  return (a * (1 - ax) + b * ax) * (1 - ay) + (c * (1 - ax) + d * ax) * ay;
}

Texture makeTexture(TextureKind kind, uint64_t seed, int size, double ppm) {
  Random rng(seed);
  cv::Mat img;
  switch (kind) {
    case TextureKind::Facade: img = facade(rng, size, ppm); break;
    case TextureKind::Asphalt: img = asphalt(rng, size); break;
    case TextureKind::Grass: img = organic(rng, size, 0.4, 0.2, size * 3, 3); break;
    case TextureKind::Roof: img = organic(rng, size, 0.35, 0.15, size, 4); break;
    case TextureKind::Bark: img = organic(rng, size, 0.3, 0.2, size * 2, 5); break;
    case TextureKind::Foliage: img = organic(rng, size, 0.35, 0.25, size * 4, 6); break;
    case TextureKind::Flat: img = cv::Mat(size, size, CV_32F, cv::Scalar(0.5)); break;
    case TextureKind::Crops: img = crops(rng, size); break;
    case TextureKind::Checkerboard: return makeCheckerboard(8, 1.0, size / 8);
  }
  cv::GaussianBlur(img, img, cv::Size(3, 3), 0.6);  // camera-like band limit, no jaggies
  cv::min(cv::max(img, 0.0), 1.0, img);
  Texture t;
  t.levels = pyramid(img);
  t.pixels_per_m = ppm;
  return t;
}

Texture makeCheckerboard(int squares, double square_m, int pps) {
  cv::Mat img(squares * pps, squares * pps, CV_32F);
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) img.at<float>(r, c) = ((r / pps + c / pps) % 2) ? 0.9f : 0.1f;
  Texture t;
  t.levels = pyramid(img);
  t.pixels_per_m = pps / square_m;
  t.wrap = false;
  return t;
}

}  // namespace orbis::sim
