#include "orbis/multiagent/HolisticIndex.h"

#include <algorithm>
#include <cmath>

namespace orbis::multiagent {

namespace {
std::vector<Candidate> best(std::vector<Candidate> all, size_t n) {
  std::stable_sort(all.begin(), all.end(), [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
  if (all.size() > n) all.resize(n);
  return all;
}
}  // namespace

std::vector<Candidate> HolisticIndex::byCosine(const Eigen::VectorXf& d, int map, double min_cosine, size_t n, double* best_out,
                                               const StandardScore& standard) const {
  std::vector<Candidate> all;
  double top = -1, sum = 0, sum2 = 0;
  size_t count = 0;
  for (size_t i = 0; i < entries_.size(); ++i) {
    const auto& e = entries_[i];
    if (e.map == map || e.descriptor.size() != d.size()) continue;
    const double c = static_cast<double>(e.descriptor.dot(d));
    top = std::max(top, c);
    sum += c;
    sum2 += c * c;
    ++count;
    if (c >= min_cosine) all.push_back({i, c, c, 0.0});
  }
  if (best_out) *best_out = top;
  if (standard.min_z > 0 && count >= std::max<size_t>(standard.min_keyframes, 2)) {
    const double mean = sum / static_cast<double>(count);
    const double sd = std::sqrt(std::max(0.0, sum2 / static_cast<double>(count) - mean * mean));
    std::vector<Candidate> kept;
    for (auto& c : all) {
      c.z = sd > 0 ? (c.cosine - mean) / sd : 0.0;
      if (sd > 0 && c.z >= standard.min_z) kept.push_back(c);
    }
    all.swap(kept);
  }
  return best(std::move(all), n);
}

void HolisticIndex::add(IndexEntry e) {
  if (e.descriptor.size() > 0) {
    if (sum_.size() == 0) sum_ = Eigen::VectorXd::Zero(e.descriptor.size());
    if (sum_.size() == e.descriptor.size()) {
      sum_ += e.descriptor.cast<double>();
      ++mean_count_;
    }
  }
  entries_.push_back(std::move(e));
}

std::vector<Candidate> HolisticIndex::byCentredCosine(const Eigen::VectorXf& d, int map, double min_score, size_t n) const {
  std::vector<Candidate> all;
  if (mean_count_ == 0 || sum_.size() != d.size()) return all;
  const Eigen::VectorXf mean = (sum_ / static_cast<double>(mean_count_)).cast<float>();
  Eigen::VectorXf q = d - mean;
  const float qn = q.norm();
  if (qn <= 1e-9f) return all;
  q /= qn;
  for (size_t i = 0; i < entries_.size(); ++i) {
    const auto& e = entries_[i];
    if (e.map == map || e.descriptor.size() != d.size()) continue;
    const Eigen::VectorXf c = e.descriptor - mean;
    const float cn = c.norm();
    if (cn <= 1e-9f) continue;
    const double score = static_cast<double>(q.dot(c) / cn);
    if (score >= min_score) all.push_back({i, score, static_cast<double>(e.descriptor.dot(d))});
  }
  return best(std::move(all), n);
}

std::vector<Candidate> HolisticIndex::byBow(const features::BowVector& bow, const Eigen::VectorXf& d, int map, double min_score,
                                            size_t n) const {
  std::vector<Candidate> all;
  for (size_t i = 0; i < entries_.size(); ++i) {
    const auto& e = entries_[i];
    if (e.map == map) continue;
    const double s = features::Vocabulary::score(bow, e.bow);
    if (s < min_score || s <= 0) continue;
    const double c = e.descriptor.size() == d.size() ? static_cast<double>(e.descriptor.dot(d)) : 0.0;
    all.push_back({i, s, c});
  }
  return best(std::move(all), n);
}

}  // namespace orbis::multiagent
