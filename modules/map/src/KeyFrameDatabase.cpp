#include "orbis/map/KeyFrameDatabase.h"

#include <algorithm>

#include "orbis/map/Map.h"

namespace orbis::map {

void KeyFrameDatabase::add(long id, const features::BowVector& bow) {
  for (const auto& [word, w] : bow) inverted_[word].push_back(id);
}

void KeyFrameDatabase::erase(long id, const features::BowVector& bow) {
  for (const auto& [word, w] : bow) {
    auto& list = inverted_[word];
    list.erase(std::remove(list.begin(), list.end(), id), list.end());
  }
}

std::map<long, int> KeyFrameDatabase::sharedWords(const features::BowVector& bow) const {
  std::map<long, int> shared;
  for (const auto& [word, w] : bow) {
    auto it = inverted_.find(word);
    if (it == inverted_.end()) continue;
    for (long kf : it->second) shared[kf]++;
  }
  return shared;
}

namespace {

/** ORB-SLAM's candidate selection shared by relocalisation and loop detection: of the keyframes
 * in `shared` (keyframe -> shared words), those sharing more than 80% of the most shared words
 * and passing `keep(keyframe, score)` are scored; scores are accumulated over each one's 10 best
 * covisible keyframes, each group represented by its best keyframe; groups within 75% of the best
 * accumulated score, best first. */
std::vector<long> bestGroups(const std::map<long, int>& shared, const features::BowVector& bow, const Map& map,
                             const std::function<bool(long, double)>& keep) {
  int max_shared = 0;
  for (const auto& [kf, n] : shared) max_shared = std::max(max_shared, n);
  const int min_shared = static_cast<int>(0.8 * max_shared);
  std::map<long, double> score;
  for (const auto& [kf, n] : shared) {
    if (n <= min_shared) continue;
    const double s = features::Vocabulary::score(bow, map.keyframe(kf).bow);
    if (keep(kf, s)) score[kf] = s;
  }
  if (score.empty()) return {};
  std::vector<std::pair<double, long>> groups;
  double best_acc = 0;
  for (const auto& [kf, s] : score) {
    double acc = s, best = s;
    long best_kf = kf;
    for (long c : map.bestCovisible(kf, 10)) {
      auto it = score.find(c);
      if (it == score.end()) continue;
      acc += it->second;
      if (it->second > best || (it->second == best && c < best_kf)) best = it->second, best_kf = c;
    }
    groups.emplace_back(acc, best_kf);
    best_acc = std::max(best_acc, acc);
  }
  std::sort(groups.begin(), groups.end(), [](const auto& a, const auto& b) { return a.first != b.first ? a.first > b.first : a.second < b.second; });
  std::vector<long> out;
  for (const auto& [acc, kf] : groups)
    if (acc > 0.75 * best_acc && std::find(out.begin(), out.end(), kf) == out.end()) out.push_back(kf);
  return out;
}

}  // namespace

std::vector<long> KeyFrameDatabase::relocalisationCandidates(const features::BowVector& bow, const Map& map) const {
  // (culled keyframes count towards the most shared words, as before, but are never candidates)
  return bestGroups(sharedWords(bow), bow, map, [&](long kf, double) { return !map.keyframe(kf).bad; });
}

std::vector<long> KeyFrameDatabase::loopCandidates(const features::BowVector& bow, const Map& map, double min_score,
                                                  const std::function<bool(long)>& exclude) const {
  std::map<long, int> shared = sharedWords(bow);
  for (auto it = shared.begin(); it != shared.end();)
    it = (map.keyframe(it->first).bad || (exclude && exclude(it->first))) ? shared.erase(it) : std::next(it);
  return bestGroups(shared, bow, map, [&](long, double s) { return s >= min_score; });
}

}  // namespace orbis::map
