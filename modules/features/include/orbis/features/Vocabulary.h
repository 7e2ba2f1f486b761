/** \file Vocabulary.h
 * A hierarchical vocabulary for binary descriptors (as DBoW2, Galvez-Lopez & Tardos 2012):
 * k-majority clustering (k-means with Hamming distance and bitwise-majority centres, k-means++
 * seeding from a fixed seed) to `depth` levels, leaves are words with idf weights, images become
 * L1-normalised tf-idf bag-of-words vectors compared with the L1 score
 * s(a, b) = 1 - 0.5 |a - b|_1. Feature vectors (features grouped by their node at a chosen level)
 * let matchers compare only descriptors that fall in the same branch.
 */
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "orbis/core/Params.h"

namespace orbis::features {

struct VocabularyParams : core::ParamsBase<VocabularyParams> {
  int branching = 10;
  int depth = 4;
  int kmeans_iterations = 10;
  int seed = 1;
  int max_descriptors = 400000;  ///< training subsample (deterministic stride)
  std::string section() const override { return "vocabulary"; }
  std::string description() const override { return "Bag-of-words vocabulary training (orbis vocab train)"; }
  void describe(core::ParamTable& t) override;
};

using BowVector = std::map<int, double>;                 ///< word id -> weight (L1-normalised)
using FeatureVector = std::map<int, std::vector<int>>;   ///< node id -> feature indices

class Vocabulary {
 public:
  /** `images`: one descriptor matrix (N x 32, CV_8U) per training image. */
  /** `stop` (may be null): when it turns true, training ends with core::Interrupted. */
  static Vocabulary train(const std::vector<cv::Mat>& images, const VocabularyParams& params,
                          const std::atomic<bool>* stop = nullptr);
  /** Binary format: magic "ORBISVOC", version, branching, depth, node count, nodes. Throws
   * InputError naming the file on a bad or truncated file. */
  static Vocabulary load(const std::string& path);
  void save(const std::string& path) const;

  /** BoW vector of an image; with `fv`, also its features grouped by their node `levels_up`
   * levels above the leaves. */
  BowVector transform(const cv::Mat& descriptors, FeatureVector* fv = nullptr, int levels_up = 2) const;
  /** Word of one descriptor. */
  int word(const uint8_t* descriptor) const;
  static double score(const BowVector& a, const BowVector& b);

  size_t words() const { return word_nodes_.size(); }
  int branching() const { return branching_; }
  int depth() const { return depth_; }
  bool empty() const { return nodes_.empty(); }
  /** Identity of the vocabulary: FNV-1a 64 over its tree (centres, links, words, idf weights).
   * Map files record it; a map is only usable with the vocabulary it was built with. */
  uint64_t fingerprint() const;

 private:
  struct Node {
    std::array<uint8_t, 32> centre{};
    std::vector<int> children;
    int parent = -1;
    int level = 0;
    int word = -1;
    double idf = 0;
  };
  void cluster(int node, const std::vector<const uint8_t*>& members, int level, uint64_t& rng, int iterations,
               const std::atomic<bool>* stop);
  int leafOf(const uint8_t* d, int levels_up, int* node_at_level) const;
  std::vector<Node> nodes_;
  std::vector<int> word_nodes_;
  int branching_ = 10, depth_ = 4;
};

}  // namespace orbis::features
