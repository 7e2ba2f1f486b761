#include "orbis/features/StereoMatcher.h"

#include <algorithm>
#include <cmath>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace orbis::features {

void StereoParams::describe(core::ParamTable& t) {
  t.add("max_descriptor_distance", max_descriptor_distance, "largest Hamming distance of a stereo match").range(0, 256);
  t.add("sad_window_px", sad_window_px, "half-size of the SAD refinement window").range(1, 20);
  t.add("sad_search_px", sad_search_px, "SAD search range around the descriptor match").range(1, 30);
  t.add("close_depth_baselines", close_depth_baselines, "close points are nearer than this many baselines").min(1);
  t.add("min_depth_m", min_depth_m, "nearest accepted depth").min(0.0);
  t.add("disparity_offset_px", disparity_offset_px, "added to every measured disparity, in pixels: a rectification residual known beforehand (the right principal point off its calibrated value); [local_mapping] disparity_offset_sigma_px estimates what remains").range(-5, 5);
}

namespace {
/** SAD between the left window at (ul, vl) and the right windows at (ur0 + inc, vl), inc in
 * [-L, L], each with its centre intensity subtracted (illumination-robust, as ORB-SLAM2); windows
 * of (2w + 1)^2 pixels; dists[inc + L]. The caller keeps every window inside its image. */
void windowSads(const cv::Mat& il, const cv::Mat& ir, int ul, int vl, int ur0, int w, int L, int* dists) {
  const int cl = il.at<uint8_t>(vl, ul);
#if defined(__SSE2__)
  // All 2L + 1 windows at once, one 16-bit lane each: exact while a window's sum fits in 16 bits
  // ((2w + 1)^2 x 510 < 65536, i.e. w <= 5) and the 16-byte loads stay inside the row.
  if (L <= 7 && w <= 5 && ur0 - L + w + 16 <= ir.cols) {
    const __m128i zero = _mm_setzero_si128();
    const __m128i centre = _mm_loadu_si128(reinterpret_cast<const __m128i*>(ir.ptr<uint8_t>(vl) + ur0 - L));
    const __m128i cr_lo = _mm_unpacklo_epi8(centre, zero), cr_hi = _mm_unpackhi_epi8(centre, zero);
    __m128i acc_lo = zero, acc_hi = zero;
    for (int dv = -w; dv <= w; ++dv) {
      const uint8_t* a = il.ptr<uint8_t>(vl + dv) + ul;
      const uint8_t* b = ir.ptr<uint8_t>(vl + dv) + ur0 - L;
      for (int du = -w; du <= w; ++du) {
        const __m128i ac = _mm_set1_epi16(static_cast<short>(a[du] - cl));
        const __m128i r = _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + du));
        const __m128i d_lo = _mm_sub_epi16(ac, _mm_sub_epi16(_mm_unpacklo_epi8(r, zero), cr_lo));
        const __m128i d_hi = _mm_sub_epi16(ac, _mm_sub_epi16(_mm_unpackhi_epi8(r, zero), cr_hi));
        acc_lo = _mm_add_epi16(acc_lo, _mm_max_epi16(d_lo, _mm_sub_epi16(zero, d_lo)));
        acc_hi = _mm_add_epi16(acc_hi, _mm_max_epi16(d_hi, _mm_sub_epi16(zero, d_hi)));
      }
    }
    alignas(16) uint16_t lanes[16];
    _mm_store_si128(reinterpret_cast<__m128i*>(lanes), acc_lo);
    _mm_store_si128(reinterpret_cast<__m128i*>(lanes + 8), acc_hi);
    for (int k = 0; k <= 2 * L; ++k) dists[k] = lanes[k];
    return;
  }
#endif
  for (int inc = -L; inc <= L; ++inc) {
    const int ur = ur0 + inc;
    const int cr = ir.at<uint8_t>(vl, ur);
    int sad = 0;
    for (int dv = -w; dv <= w; ++dv) {
      const uint8_t* a = il.ptr<uint8_t>(vl + dv) + ul;
      const uint8_t* b = ir.ptr<uint8_t>(vl + dv) + ur;
      for (int du = -w; du <= w; ++du) sad += std::abs((a[du] - cl) - (b[du] - cr));
    }
    dists[inc + L] = sad;
  }
}
}  // namespace

StereoMatcher::StereoMatcher(const StereoParams& p, const OrbExtractor& e) : params_(p), extractor_(e) {
  params_.validate();
}

std::vector<StereoMatch> StereoMatcher::match(const OrbFeatures& L, const OrbFeatures& R, const std::vector<cv::Mat>& lp,
                                              const std::vector<cv::Mat>& rp, double fx, double baseline) const {
  std::vector<StereoMatch> out;
  if (L.keypoints.empty() || R.keypoints.empty()) return out;
  const int rows = lp[0].rows;
  // Right keypoints indexed by the rows their band covers, with what the search tests first.
  struct Candidate {
    float x;
    int octave;
    int index;
  };
  std::vector<std::vector<Candidate>> by_row(static_cast<size_t>(rows));
  for (int i = 0; i < static_cast<int>(R.keypoints.size()); ++i) {
    const auto& k = R.keypoints[static_cast<size_t>(i)];
    const double r = 2.0 * extractor_.scales()[static_cast<size_t>(k.octave)];
    const int y0 = std::max(0, static_cast<int>(std::floor(k.pt.y - r))), y1 = std::min(rows - 1, static_cast<int>(std::ceil(k.pt.y + r)));
    for (int y = y0; y <= y1; ++y) by_row[static_cast<size_t>(y)].push_back({k.pt.x, k.octave, i});
  }
  const double min_d = 0, max_d = fx * baseline / std::max(params_.min_depth_m, 1e-6);
  const int w = params_.sad_window_px, L_search = params_.sad_search_px;
  std::vector<std::pair<int, size_t>> sad_scores;
  for (int i = 0; i < static_cast<int>(L.keypoints.size()); ++i) {
    const auto& kl = L.keypoints[static_cast<size_t>(i)];
    const int y = static_cast<int>(std::lround(kl.pt.y));
    if (y < 0 || y >= rows) continue;
    const double min_u = kl.pt.x - max_d, max_u = kl.pt.x - min_d;
    int best = params_.max_descriptor_distance + 1, best_j = -1;
    const uint8_t* dl = L.descriptors.ptr<uint8_t>(i);
    for (const Candidate& kr : by_row[static_cast<size_t>(y)]) {
      if (kr.octave < kl.octave - 1 || kr.octave > kl.octave + 1) continue;
      if (kr.x < min_u || kr.x > max_u) continue;
      const int j = kr.index;
      const int d = descriptorDistance(dl, R.descriptors.ptr<uint8_t>(j));
      if (d < best) {
        best = d;
        best_j = j;
      }
    }
    if (best_j < 0) continue;
    // SAD refinement on the left keypoint's level.
    const int lv = kl.octave;
    const double s = extractor_.scales()[static_cast<size_t>(lv)];
    const cv::Mat& il = lp[static_cast<size_t>(lv)];
    const cv::Mat& ir = rp[static_cast<size_t>(lv)];
    // Level-0 <-> level coordinates with the level's exact size ratio (see OrbExtractor).
    const double sx = static_cast<double>(lp[0].cols) / il.cols, sy = static_cast<double>(lp[0].rows) / il.rows;
    (void)s;
    const int ul = static_cast<int>(std::lround((kl.pt.x + 0.5) / sx - 0.5)), vl = static_cast<int>(std::lround((kl.pt.y + 0.5) / sy - 0.5));
    const int ur0 = static_cast<int>(std::lround((R.keypoints[static_cast<size_t>(best_j)].pt.x + 0.5) / sx - 0.5));
    if (vl - w < 0 || vl + w >= il.rows || ul - w < 0 || ul + w >= il.cols) continue;
    if (ur0 - L_search - w < 0 || ur0 + L_search + w >= ir.cols) continue;
    int dists[2 * 30 + 1];  // sad_search_px <= 30
    windowSads(il, ir, ul, vl, ur0, w, L_search, dists);
    int best_sad = INT32_MAX, best_inc = 0;
    for (int inc = -L_search; inc <= L_search; ++inc)
      if (dists[inc + L_search] < best_sad) best_sad = dists[inc + L_search], best_inc = inc;
    if (best_inc == -L_search || best_inc == L_search) continue;  // minimum at the border: no fit
    const double d1 = dists[best_inc + L_search - 1], d2 = dists[best_inc + L_search], d3 = dists[best_inc + L_search + 1];
    // Parabola through the three SAD values around the minimum (an equiangular fit, tried for
    // the L1 cost, measured worse on simulated pairs: 0.30 vs 0.25 px median at octave 0).
    const double denom = 2.0 * (d1 + d3 - 2.0 * d2);
    const double delta = denom != 0 ? (d1 - d3) / denom : 0.0;
    if (delta < -1 || delta > 1) continue;
    const double u_right = (ur0 + best_inc + delta + 0.5) * sx - 0.5 - params_.disparity_offset_px;
    const double disparity = kl.pt.x - u_right;
    if (disparity <= min_d || disparity >= max_d) continue;
    StereoMatch m;
    m.left = i;
    m.right = best_j;
    m.disparity_px = disparity;
    m.depth_m = fx * baseline / disparity;
    m.u_right = u_right;
    m.close = m.depth_m < params_.close_depth_baselines * baseline;
    sad_scores.emplace_back(best_sad, out.size());
    out.push_back(m);
  }
  if (out.empty()) return out;
  // Reject matches whose SAD is far above the median.
  std::vector<int> sads;
  for (const auto& s : sad_scores) sads.push_back(s.first);
  std::nth_element(sads.begin(), sads.begin() + sads.size() / 2, sads.end());
  const double limit = 1.5 * 1.4 * sads[sads.size() / 2];
  std::vector<StereoMatch> kept;
  for (const auto& [sad, index] : sad_scores)
    if (sad <= limit) kept.push_back(out[index]);
  return kept;
}

}  // namespace orbis::features
