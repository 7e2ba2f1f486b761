/** \file KeyFrameDatabase.h
 * The inverted file of a map (bag-of-words word -> keyframes), for relocalisation candidates
 * as ORB-SLAM's KeyFrameDatabase and, next, for loop candidates.
 */
#pragma once

#include <functional>
#include <map>
#include <vector>

#include "orbis/features/Vocabulary.h"

namespace orbis::map {

class Map;

class KeyFrameDatabase {
 public:
  void add(long keyframe, const features::BowVector& bow);
  void erase(long keyframe, const features::BowVector& bow);
  void clear() { inverted_.clear(); }
  /** The inverted file itself (word -> keyframes in insertion order): what a map file stores. */
  const std::map<int, std::vector<long>>& inverted() const { return inverted_; }
  void restore(std::map<int, std::vector<long>> inverted) { inverted_ = std::move(inverted); }
  /** Keyframes sharing a word with `bow`, with the number of shared words. */
  std::map<long, int> sharedWords(const features::BowVector& bow) const;
  /** ORB-SLAM's DetectRelocalizationCandidates: keyframes sharing at least 80% of the most
   * shared words, scores accumulated over covisible groups, groups within 75% of the best; best
   * group first. */
  std::vector<long> relocalisationCandidates(const features::BowVector& bow, const Map& map) const;
  /** ORB-SLAM's DetectLoopCandidates: keyframes not in `exclude` (the query's own neighbours)
   * sharing at least 80% of the most shared words and scoring at least `min_score` (the query's
   * lowest score against its covisible keyframes), accumulated over covisible groups (only
   * members above `min_score` count), groups within 75% of the best; best group first, each
   * group represented by its best keyframe. `exclude` drops keyframes (neighbours, recent ones, a GPS gate). */
  std::vector<long> loopCandidates(const features::BowVector& bow, const Map& map, double min_score,
                                   const std::function<bool(long)>& exclude) const;

 private:
  std::map<int, std::vector<long>> inverted_;
};

}  // namespace orbis::map
