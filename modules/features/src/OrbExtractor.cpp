#include "orbis/features/OrbExtractor.h"

#include <opencv2/features2d.hpp>
#if defined(__SSE2__)
#include <emmintrin.h>
#if defined(__x86_64__)
#include <immintrin.h>
#endif
#endif
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstring>
#include <array>
#include <cmath>
#include <numeric>

#include "orbis/core/Error.h"
#include "orbis/core/SplitMix.h"

namespace orbis::features {

void OrbParams::describe(core::ParamTable& t) {
  t.add("features", features, "keypoints per image").range(10, 50000);
  t.add("scale_factor", scale_factor, "pyramid scale between levels").min(1.0, false).max(2.0);
  t.add("levels", levels, "pyramid levels").range(1, 16);
  t.add("fast_threshold", fast_threshold, "initial FAST threshold").range(1, 255);
  t.add("fast_min_threshold", fast_min_threshold, "FAST threshold in cells where the initial finds nothing").range(1, 255);
  t.add("cell_px", cell_px, "FAST grid cell size").range(8, 200);
}

void OrbParams::checkConsistency(std::vector<std::string>& problems) const {
  if (fast_min_threshold > fast_threshold) problems.push_back("fast_min_threshold must not exceed fast_threshold");
}

namespace {
double uniform01(uint64_t& state) { return core::splitMixUniform(state); }
}  // namespace

OrbExtractor::OrbExtractor(const OrbParams& p) : params_(p) {
  params_.validate();
  scale_.resize(p.levels);
  sigma2_.resize(p.levels);
  for (int i = 0; i < p.levels; ++i) {
    scale_[i] = std::pow(p.scale_factor, i);
    sigma2_[i] = scale_[i] * scale_[i];
  }
  // Features per level: a geometric series with ratio 1/scale, summing to `features`.
  const double f = 1.0 / p.scale_factor;
  double n = p.features * (1 - f) / (1 - std::pow(f, p.levels));
  int sum = 0;
  per_level_.resize(p.levels);
  for (int i = 0; i < p.levels - 1; ++i) {
    per_level_[i] = static_cast<int>(std::lround(n));
    sum += per_level_[i];
    n *= f;
  }
  per_level_[p.levels - 1] = std::max(p.features - sum, 0);
  // Circular patch for the intensity centroid.
  umax_.resize(kHalfPatch + 1);
  for (int v = 0; v <= kHalfPatch; ++v)
    umax_[v] = static_cast<int>(std::floor(std::sqrt(kHalfPatch * kHalfPatch - v * v + 0.5)));
  // BRIEF pairs from an isotropic Gaussian (sigma = patch/5), kept inside radius 13 so that any
  // rotation stays within the smoothed patch.
  uint64_t state = 0x0bb15;
  const double sigma = kPatchSize / 5.0, radius = 13.0;
  std::vector<cv::Point> pattern;
  while (pattern.size() < kPatternPoints) {
    const double u1 = std::max(uniform01(state), 1e-12), u2 = uniform01(state);
    const double r = sigma * std::sqrt(-2 * std::log(u1));
    const double x = r * std::cos(2 * M_PI * u2), y = r * std::sin(2 * M_PI * u2);
    if (x * x + y * y > radius * radius) continue;
    const cv::Point pt(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y)));
    // No degenerate pair (both points equal).
    if (pattern.size() % 2 == 1 && pattern.back() == pt) continue;
    pattern.push_back(pt);
  }
  // Distinct points in order of first use.
  for (const auto& pt : pattern) {
    size_t d = 0;
    while (d < pattern_x_.size() && !(pattern_x_[d] == pt.x && pattern_y_[d] == pt.y)) ++d;
    if (d == pattern_x_.size()) pattern_x_.push_back(pt.x), pattern_y_.push_back(pt.y);
    pattern_point_.push_back(static_cast<uint16_t>(d));
  }
}

#if defined(__x86_64__)
namespace {
/** Half-away-from-zero rounding of four doubles, exact (the SSE2 path's). */
__attribute__((target("avx2"))) inline __m128i roundHalfAway4(__m256d f, __m256d half, __m256d mhalf, __m256d one) {
  const __m256d t = _mm256_round_pd(f, _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC);
  const __m256d rest = _mm256_sub_pd(f, t);  // exact
  const __m256d adj = _mm256_sub_pd(_mm256_and_pd(_mm256_cmp_pd(rest, half, _CMP_GE_OQ), one),
                                    _mm256_and_pd(_mm256_cmp_pd(rest, mhalf, _CMP_LE_OQ), one));
  return _mm256_cvttpd_epi32(_mm256_add_pd(t, adj));  // an integer already: exact
}

/** rotatePattern's loop four points at a time (AVX2), with the same double operations in the
 * same order (no fused multiply-add) and the same exact rounding: bit-identical offsets. Returns
 * how many points it did (a multiple of 4). */
__attribute__((target("avx2"))) size_t rotatePatternAvx2(const double* px, const double* py, size_t n, double ca, double sa,
                                                          int step, int* offset) {
  const __m256d vca = _mm256_set1_pd(ca), vsa = _mm256_set1_pd(sa), half = _mm256_set1_pd(0.5), mhalf = _mm256_set1_pd(-0.5),
                one = _mm256_set1_pd(1.0);
  const __m128i vstep = _mm_set1_epi32(step);
  size_t j = 0;
  for (; j + 4 <= n; j += 4) {
    const __m256d X = _mm256_loadu_pd(px + j), Y = _mm256_loadu_pd(py + j);
    const __m256d fx = _mm256_sub_pd(_mm256_mul_pd(X, vca), _mm256_mul_pd(Y, vsa));
    const __m256d fy = _mm256_add_pd(_mm256_mul_pd(X, vsa), _mm256_mul_pd(Y, vca));
    const __m128i o = _mm_add_epi32(_mm_mullo_epi32(roundHalfAway4(fy, half, mhalf, one), vstep), roundHalfAway4(fx, half, mhalf, one));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(offset + j), o);
  }
  return j;
}

// A static initialiser may run before libgcc's CPU detection: initialise it first.
const bool kHasAvx2 = [] {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") != 0;
}();
}  // namespace
#endif

void OrbExtractor::rotatePattern(double ca, double sa, int step, int* offset) const {
  // x = lround(px ca - py sa), y = lround(px sa + py ca), offset = y step + x: the same products,
  // difference and sum as the scalar expression (no fused multiply-add), then an exact
  // half-away-from-zero rounding (truncate; the remainder is exact), two points at a time.
  const double* px = pattern_x_.data();
  const double* py = pattern_y_.data();
  const size_t n = pattern_x_.size();
#if defined(__x86_64__)
  size_t j = kHasAvx2 ? rotatePatternAvx2(px, py, n, ca, sa, step, offset) : 0;
#else
  size_t j = 0;
#endif
#if defined(__SSE2__)
  alignas(16) int xs[4], ys[4];
  const __m128d vca = _mm_set1_pd(ca), vsa = _mm_set1_pd(sa), half = _mm_set1_pd(0.5), mhalf = _mm_set1_pd(-0.5);
  auto round2 = [&](__m128d f) {
    const __m128i t = _mm_cvttpd_epi32(f);  // two ints in the low lanes
    const __m128d rest = _mm_sub_pd(f, _mm_cvtepi32_pd(t));
    // Comparison masks are 64-bit lanes of all ones (-1): keep their low halves as two ints.
    const __m128i up = _mm_shuffle_epi32(_mm_castpd_si128(_mm_cmpge_pd(rest, half)), _MM_SHUFFLE(3, 3, 2, 0));
    const __m128i down = _mm_shuffle_epi32(_mm_castpd_si128(_mm_cmple_pd(rest, mhalf)), _MM_SHUFFLE(3, 3, 2, 0));
    return _mm_add_epi32(_mm_sub_epi32(t, up), down);
  };
  for (; j + 2 <= n; j += 2) {
    const __m128d X = _mm_loadu_pd(px + j), Y = _mm_loadu_pd(py + j);
    const __m128d fx = _mm_sub_pd(_mm_mul_pd(X, vca), _mm_mul_pd(Y, vsa));
    const __m128d fy = _mm_add_pd(_mm_mul_pd(X, vsa), _mm_mul_pd(Y, vca));
    _mm_store_si128(reinterpret_cast<__m128i*>(xs), round2(fx));
    _mm_store_si128(reinterpret_cast<__m128i*>(ys), round2(fy));
    offset[j] = ys[0] * step + xs[0];
    offset[j + 1] = ys[1] * step + xs[1];
  }
#endif
  for (; j < n; ++j) {
    const double fx = px[j] * ca - py[j] * sa, fy = px[j] * sa + py[j] * ca;
    offset[j] = static_cast<int>(roundHalfAway(fy)) * step + static_cast<int>(roundHalfAway(fx));
  }
}

std::vector<cv::Mat> OrbExtractor::pyramid(const cv::Mat& image) const {
  std::vector<cv::Mat> levels(params_.levels);
  levels[0] = image;
  for (int i = 1; i < params_.levels; ++i) {
    const cv::Size sz(static_cast<int>(std::lround(image.cols / scale_[i])), static_cast<int>(std::lround(image.rows / scale_[i])));
    cv::resize(levels[i - 1], levels[i], sz, 0, 0, cv::INTER_LINEAR);
  }
  return levels;
}

namespace {
/** A node of the distribution's quadtree: its rectangle and its keypoints, the range [begin, end)
 * of one index array shared by all nodes (each node's indices stay in ascending order). */
struct Node {
  int x0, y0, x1, y1;
  int begin, end;
  int size() const { return end - begin; }
  bool splittable() const { return size() > 1 && (x1 - x0) > 1 && (y1 - y0) > 1; }
};
}  // namespace

std::vector<cv::KeyPoint> OrbExtractor::distribute(std::vector<cv::KeyPoint>& kps, int x0, int y0, int x1, int y1,
                                                   int wanted) const {
  if (kps.empty() || wanted <= 0) return {};
  const int n = static_cast<int>(kps.size());
  // Initial nodes: about square, side by side along the longer axis; keypoints by a stable
  // counting sort into them.
  const int n_init = std::max(1, static_cast<int>(std::lround(static_cast<double>(x1 - x0) / (y1 - y0))));
  const double w = static_cast<double>(x1 - x0) / n_init;
  std::vector<int> bin(static_cast<size_t>(n)), count(static_cast<size_t>(n_init) + 1, 0);
  for (int k = 0; k < n; ++k) {
    bin[static_cast<size_t>(k)] = std::min(n_init - 1, static_cast<int>((kps[static_cast<size_t>(k)].pt.x - x0) / w));
    ++count[static_cast<size_t>(bin[static_cast<size_t>(k)]) + 1];
  }
  for (int i = 0; i < n_init; ++i) count[static_cast<size_t>(i) + 1] += count[static_cast<size_t>(i)];
  std::vector<int> index(static_cast<size_t>(n)), scratch(static_cast<size_t>(n));
  {
    std::vector<int> fill(count.begin(), count.end() - 1);
    for (int k = 0; k < n; ++k) index[static_cast<size_t>(fill[static_cast<size_t>(bin[static_cast<size_t>(k)])]++)] = k;
  }
  std::vector<Node> nodes;
  nodes.reserve(static_cast<size_t>(std::max(wanted, n_init)) + 4);
  for (int i = 0; i < n_init; ++i)
    if (count[static_cast<size_t>(i) + 1] > count[static_cast<size_t>(i)])
      nodes.push_back({x0 + static_cast<int>(std::lround(i * w)), y0, x0 + static_cast<int>(std::lround((i + 1) * w)), y1,
                       count[static_cast<size_t>(i)], count[static_cast<size_t>(i) + 1]});

  // The four quadrants of a node, in the order 0 1 / 2 3, empty ones left out; its index range is
  // partitioned stably, so every child's indices stay ascending.
  auto split = [&](const Node& nd, std::vector<Node>& out) {
    const int mx = (nd.x0 + nd.x1) / 2, my = (nd.y0 + nd.y1) / 2;
    int c[4] = {0, 0, 0, 0};
    for (int j = nd.begin; j < nd.end; ++j) {
      const auto& p = kps[static_cast<size_t>(index[static_cast<size_t>(j)])].pt;
      const int q = (p.x >= mx ? 1 : 0) + (p.y >= my ? 2 : 0);
      scratch[static_cast<size_t>(j)] = q;
      ++c[q];
    }
    int start[4], pos[4];
    start[0] = nd.begin;
    for (int q = 1; q < 4; ++q) start[q] = start[q - 1] + c[q - 1];
    for (int q = 0; q < 4; ++q) pos[q] = start[q];
    // Indices go to `bin` (reused as the destination), then back in place.
    for (int j = nd.begin; j < nd.end; ++j) bin[static_cast<size_t>(pos[scratch[static_cast<size_t>(j)]]++)] = index[static_cast<size_t>(j)];
    std::copy(bin.begin() + nd.begin, bin.begin() + nd.end, index.begin() + nd.begin);
    const Node q4[4] = {{nd.x0, nd.y0, mx, my, 0, 0}, {mx, nd.y0, nd.x1, my, 0, 0}, {nd.x0, my, mx, nd.y1, 0, 0}, {mx, my, nd.x1, nd.y1, 0, 0}};
    for (int q = 0; q < 4; ++q)
      if (c[q] > 0) {
        Node ch = q4[q];
        ch.begin = start[q];
        ch.end = start[q] + c[q];
        out.push_back(ch);
      }
  };
  std::vector<Node> next;
  std::vector<size_t> order;
  std::vector<char> erased;
  while (static_cast<int>(nodes.size()) < wanted) {
    size_t splittable = 0;
    for (const auto& nd : nodes) splittable += nd.splittable() ? 1 : 0;
    if (splittable == 0) break;
    const size_t before = nodes.size();
    if (static_cast<int>(nodes.size() + 3 * splittable) <= wanted) {
      // Every splittable node is replaced, in place, by its children.
      next.clear();
      for (const auto& nd : nodes) {
        if (nd.splittable())
          split(nd, next);
        else
          next.push_back(nd);
      }
      nodes.swap(next);
    } else {
      // Near the target: split the most populated nodes first, one at a time; the children go
      // to the end and the parent leaves its place.
      order.clear();
      for (size_t i = 0; i < nodes.size(); ++i)
        if (nodes[i].splittable()) order.push_back(i);
      std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return nodes[a].size() > nodes[b].size(); });
      const size_t original = nodes.size();
      erased.assign(original, 0);
      size_t live = original;
      for (size_t i : order) {
        if (static_cast<int>(live) >= wanted) break;
        const size_t added_before = nodes.size();
        const Node parent = nodes[i];
        split(parent, nodes);
        erased[i] = 1;
        live += nodes.size() - added_before;
        --live;
      }
      size_t o = 0;
      for (size_t i = 0; i < nodes.size(); ++i)
        if (i >= original || !erased[i]) nodes[o++] = nodes[i];
      nodes.resize(o);
    }
    if (nodes.size() == before) break;
  }
  std::vector<cv::KeyPoint> out;
  out.reserve(nodes.size());
  for (const auto& nd : nodes) {
    int best = index[static_cast<size_t>(nd.begin)];
    for (int j = nd.begin; j < nd.end; ++j) {
      const int k = index[static_cast<size_t>(j)];
      if (kps[static_cast<size_t>(k)].response > kps[static_cast<size_t>(best)].response) best = k;
    }
    out.push_back(kps[static_cast<size_t>(best)]);
  }
  // Strongest first, so that truncation keeps the best (ties by position: deterministic).
  std::stable_sort(out.begin(), out.end(), [](const cv::KeyPoint& a, const cv::KeyPoint& b) {
    if (a.response != b.response) return a.response > b.response;
    if (a.pt.y != b.pt.y) return a.pt.y < b.pt.y;
    return a.pt.x < b.pt.x;
  });
  if (static_cast<int>(out.size()) > wanted) out.resize(static_cast<size_t>(wanted));
  return out;
}

OrbFeatures OrbExtractor::extract(const cv::Mat& image) const {
  if (image.empty() || image.type() != CV_8UC1) throw core::InputError("ORB extraction needs an 8-bit grey image");
  OrbFeatures out;
  out.pyramid = pyramid(image);
  const auto& levels = out.pyramid;
  // Every level's descriptors go straight into one matrix (the levels' quotas sum to `features`,
  // and no level keeps more than its quota); the rows used are kept at the end.
  cv::Mat all_descriptors(std::max(1, params_.features), 32, CV_8U);
  int rows_used = 0;
  out.keypoints.reserve(static_cast<size_t>(params_.features));
  for (int lv = 0; lv < params_.levels; ++lv) {
    const cv::Mat& img = levels[lv];
    const int min_x = kEdge - 3, min_y = kEdge - 3, max_x = img.cols - kEdge + 3, max_y = img.rows - kEdge + 3;
    if (max_x - min_x < 2 * kEdge || max_y - min_y < 2 * kEdge) continue;
    // FAST with the initial threshold over the whole level, then the fallback threshold in the
    // grid cells where it found nothing (same result as per-cell detection, far fewer calls).
    // Keypoint buffers reused by later calls on this thread (no reallocation as FAST fills them).
    thread_local std::vector<cv::KeyPoint> candidates, kp;
    candidates.clear();
    const int cols = std::max(1, (max_x - min_x) / params_.cell_px), rows = std::max(1, (max_y - min_y) / params_.cell_px);
    const double cw = static_cast<double>(max_x - min_x) / cols, ch = static_cast<double>(max_y - min_y) / rows;
    std::vector<int> per_cell(static_cast<size_t>(cols * rows), 0);
    auto accept = [&](cv::KeyPoint k, int x0, int y0, int only_cell) {
      k.pt.x += static_cast<float>(x0);
      k.pt.y += static_cast<float>(y0);
      if (k.pt.x < kEdge || k.pt.y < kEdge || k.pt.x >= img.cols - kEdge || k.pt.y >= img.rows - kEdge) return;
      const int c = std::min(cols - 1, static_cast<int>((k.pt.x - min_x) / cw));
      const int r = std::min(rows - 1, static_cast<int>((k.pt.y - min_y) / ch));
      if (only_cell >= 0 && r * cols + c != only_cell) return;
      per_cell[static_cast<size_t>(r * cols + c)]++;
      candidates.push_back(k);
    };
    cv::FAST(img(cv::Rect(min_x, min_y, max_x - min_x, max_y - min_y)), kp, params_.fast_threshold, true);
    candidates.reserve(kp.size());
    for (const auto& k : kp) accept(k, min_x, min_y, -1);
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) {
        if (per_cell[static_cast<size_t>(r * cols + c)] > 0) continue;
        const int x0 = min_x + static_cast<int>(c * cw), y0 = min_y + static_cast<int>(r * ch);
        const int x1 = std::min(max_x, min_x + static_cast<int>((c + 1) * cw) + 6);
        const int y1 = std::min(max_y, min_y + static_cast<int>((r + 1) * ch) + 6);
        if (x1 - x0 < 7 || y1 - y0 < 7) continue;
        cv::FAST(img(cv::Rect(x0, y0, x1 - x0, y1 - y0)), kp, params_.fast_min_threshold, true);
        for (const auto& k : kp) accept(k, x0, y0, r * cols + c);
      }
    auto kept = distribute(candidates, min_x, min_y, max_x, max_y, per_level_[lv]);
    // Orientation by intensity centroid on the unsmoothed level.
    for (auto& k : kept) {
      const int cx = static_cast<int>(std::lround(k.pt.x)), cy = static_cast<int>(std::lround(k.pt.y));
      int m01 = 0, m10 = 0;
      const uint8_t* centre = img.ptr<uint8_t>(cy) + cx;
      for (int u = -kHalfPatch; u <= kHalfPatch; ++u) m10 += u * centre[u];
      const int step = static_cast<int>(img.step1());
      for (int v = 1; v <= kHalfPatch; ++v) {
        int v_sum = 0;
        for (int u = -umax_[v]; u <= umax_[v]; ++u) {
          const int up = centre[u + v * step], down = centre[u - v * step];
          v_sum += up - down;
          m10 += u * (up + down);
        }
        m01 += v * v_sum;
      }
      k.angle = static_cast<float>(cv::fastAtan2(static_cast<float>(m01), static_cast<float>(m10)));
      k.octave = lv;
      k.size = static_cast<float>(kPatchSize * scale_[lv]);
    }
    // Rotated BRIEF on the smoothed level: the pattern rotated once per keypoint into offsets
    // from its centre (rounded as std::lround, half away from zero), then 256 comparisons.
    // The smoothed level lives in a per-thread buffer that later calls reuse (extract() runs on
    // several threads at once; a fresh level-0 buffer would cost page faults at every call).
    thread_local std::vector<cv::Mat> blurred_levels;
    if (blurred_levels.size() < static_cast<size_t>(params_.levels)) blurred_levels.resize(static_cast<size_t>(params_.levels));
    cv::Mat& blurred = blurred_levels[static_cast<size_t>(lv)];
    cv::GaussianBlur(img, blurred, cv::Size(7, 7), 2, 2, cv::BORDER_REFLECT_101);
    if (rows_used + static_cast<int>(kept.size()) > all_descriptors.rows) throw core::Error("ORB extraction: more keypoints than the levels' quotas");
    cv::Mat desc = all_descriptors.rowRange(rows_used, rows_used + static_cast<int>(kept.size()));
    rows_used += static_cast<int>(kept.size());
    const int bstep = static_cast<int>(blurred.step1());
    std::array<int, kPatternPoints> distinct_offset{}, offset{};
    for (size_t i = 0; i < kept.size(); ++i) {
      const auto& k = kept[i];
      const double a = k.angle * M_PI / 180.0, ca = std::cos(a), sa = std::sin(a);
      const int cx = static_cast<int>(roundHalfAway(k.pt.x)), cy = static_cast<int>(roundHalfAway(k.pt.y));
      rotatePattern(ca, sa, bstep, distinct_offset.data());
      for (size_t j = 0; j < kPatternPoints; ++j) offset[j] = distinct_offset[pattern_point_[j]];
      const uint8_t* centre = blurred.ptr<uint8_t>(cy) + cx;
      uint8_t* d = desc.ptr<uint8_t>(static_cast<int>(i));
      for (int byte = 0; byte < 32; ++byte) {
        uint8_t value = 0;
        for (int bit = 0; bit < 8; ++bit) {
          const int pair = byte * 8 + bit;
          if (centre[offset[static_cast<size_t>(2 * pair)]] < centre[offset[static_cast<size_t>(2 * pair + 1)]]) value |= static_cast<uint8_t>(1 << bit);
        }
        d[byte] = value;
      }
    }
    // Level pixel centres to level-0 coordinates. Each resize maps centres as
    // (x + 0.5) * W_prev / W_cur - 0.5, so the composition is exact with the level's true size
    // ratio; scaling by scale^level alone would shift keypoints by 0.5 (scale - 1) px, a bearing
    // bias that changes as points move between levels (a slow yaw drift when driving forward).
    const double sx = static_cast<double>(image.cols) / img.cols, sy = static_cast<double>(image.rows) / img.rows;
    for (auto& k : kept) {
      k.pt.x = static_cast<float>((k.pt.x + 0.5) * sx - 0.5);
      k.pt.y = static_cast<float>((k.pt.y + 0.5) * sy - 0.5);
      out.keypoints.push_back(k);
    }
  }
  // Fewer than the quota (a low-texture image): a copy of the rows, so no frame or keyframe holds
  // unused rows.
  if (rows_used == all_descriptors.rows)
    out.descriptors = all_descriptors;
  else if (rows_used > 0)
    out.descriptors = all_descriptors.rowRange(0, rows_used).clone();
  else
    out.descriptors.create(0, 32, CV_8U);
  return out;
}

// The hardware popcount where the CPU has one (chosen at load time; the same distances either way).
// (One plain version under TSan: ORBIS_NO_TARGET_CLONES, CMakeLists.txt.)
#ifdef ORBIS_NO_TARGET_CLONES
#define ORBIS_POPCNT_CLONES
#else
#define ORBIS_POPCNT_CLONES __attribute__((target_clones("popcnt", "default")))
#endif
ORBIS_POPCNT_CLONES int descriptorDistance(const uint8_t* a, const uint8_t* b) {
  uint64_t wa[4], wb[4];
  std::memcpy(wa, a, 32);  // any alignment (a row of a descriptor matrix is 8-byte aligned, a view need not be)
  std::memcpy(wb, b, 32);
  int d = 0;
  for (int i = 0; i < 4; ++i) d += __builtin_popcountll(wa[i] ^ wb[i]);
  return d;
}

int descriptorDistance(const cv::Mat& a, const cv::Mat& b) { return descriptorDistance(a.ptr<uint8_t>(), b.ptr<uint8_t>()); }

}  // namespace orbis::features
