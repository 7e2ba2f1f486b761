/** \file HolisticIndex.h
 * The keyframes of every agent's maps with their holistic descriptors and bags of words: where
 * a new keyframe looks for inter-map loop candidates. Holistic: cosine similarity (descriptors
 * are unit vectors) against every keyframe of the other maps, and an early exit when the best is
 * below the threshold (nothing is ORB-matched then: the saving CALC-CSLAM measures). Bag of
 * words: the vocabulary's score against the same keyframes, best first (the reference detector).
 */
#pragma once

#include <Eigen/Core>

#include <vector>

#include "orbis/features/Vocabulary.h"

namespace orbis::multiagent {

struct IndexEntry {
  int agent = -1, map = -1;
  long keyframe = -1;
  double time_s = 0;
  Eigen::VectorXf descriptor;  ///< unit norm (holistic)
  features::BowVector bow;
};

struct Candidate {
  size_t entry = 0;    ///< in HolisticIndex::entries()
  double score = 0;    ///< the ranking score (cosine or bag of words)
  double cosine = 0;   ///< the holistic cosine (also in bow mode, when descriptors exist)
  double z = 0;        ///< holistic: the cosine's standard score among the query's cosines to every other map's keyframe (0: not computed)
};

/** The standard-score test of byCosine: a candidate's cosine must stand out from the query's
 * cosines to every keyframe of the other maps by `min_z` standard deviations. */
struct StandardScore {
  double min_z = 0;            ///< 0: off
  size_t min_keyframes = 30;   ///< fewer other-map keyframes than this: no test (too few for a spread)
};

class HolisticIndex {
 public:
  void add(IndexEntry e);
  const std::vector<IndexEntry>& entries() const { return entries_; }
  /** Holistic: up to `n` keyframes of maps other than `map` with cosine >= `min_cosine`, best
   * first (ties by age). `best` receives the best cosine over them (-1 when there are none).
   * With `standard.min_z` > 0, a candidate must also have a standard score z = (cosine - mean) /
   * sd of at least that, the mean and sd over the query's cosines to every keyframe of the other
   * maps: a place that looks like everywhere (a holistic descriptor of streets that are all
   * alike) is not one that looks like this place in particular. */
  std::vector<Candidate> byCosine(const Eigen::VectorXf& descriptor, int map, double min_cosine, size_t n, double* best = nullptr,
                                  const StandardScore& standard = {}) const;
  /** The same on mean-centred descriptors: the cosine of (d - mean) and (e - mean), the mean over
   * every keyframe added so far (of all agents). What every street shares (sky above, road
   * below, the facades' common texture) is taken out, so the score says how much two views
   * share beyond that. The Candidate's `cosine` stays the plain cosine. */
  std::vector<Candidate> byCentredCosine(const Eigen::VectorXf& descriptor, int map, double min_score, size_t n) const;
  /** Keyframes whose descriptors form the mean. */
  size_t meanCount() const { return mean_count_; }
  /** Bag of words: up to `n` keyframes of other maps with score >= `min_score`, best first. */
  std::vector<Candidate> byBow(const features::BowVector& bow, const Eigen::VectorXf& descriptor, int map, double min_score,
                               size_t n) const;

 private:
  std::vector<IndexEntry> entries_;
  Eigen::VectorXd sum_;  ///< of every descriptor added (double: no drift over long runs)
  size_t mean_count_ = 0;
};

}  // namespace orbis::multiagent
