#include "orbis/features/Vocabulary.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>

#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"
#include "orbis/core/SplitMix.h"

namespace orbis::features {

void VocabularyParams::describe(core::ParamTable& t) {
  t.add("branching", branching, "children per node (k)").range(2, 64);
  t.add("depth", depth, "levels (words = k^depth at most)").range(1, 8);
  t.add("kmeans_iterations", kmeans_iterations, "k-majority iterations per node").range(1, 100);
  t.add("seed", seed, "seed of the k-means++ initialisation").min(0);
  t.add("max_descriptors", max_descriptors, "largest training set (evenly subsampled)").min(1000);
}

namespace {
inline int hamming(const uint8_t* a, const uint8_t* b) {
  uint64_t x[4], y[4];
  std::memcpy(x, a, 32);
  std::memcpy(y, b, 32);
  return __builtin_popcountll(x[0] ^ y[0]) + __builtin_popcountll(x[1] ^ y[1]) + __builtin_popcountll(x[2] ^ y[2]) +
         __builtin_popcountll(x[3] ^ y[3]);
}
uint64_t next(uint64_t& s) { return core::splitMix64(s); }
double uniform(uint64_t& s) { return core::splitMixUniform(s); }
}  // namespace

void Vocabulary::cluster(int node, const std::vector<const uint8_t*>& members, int level, uint64_t& rng, int iterations,
                         const std::atomic<bool>* stop) {
  if (level >= depth_ || members.size() <= 1) return;
  const int k = std::min<int>(branching_, static_cast<int>(members.size()));
  // k-means++ seeding with Hamming distance.
  std::vector<std::array<uint8_t, 32>> centres;
  std::array<uint8_t, 32> c{};
  std::memcpy(c.data(), members[static_cast<size_t>(next(rng) % members.size())], 32);
  centres.push_back(c);
  std::vector<double> d2(members.size(), 1e18);
  while (static_cast<int>(centres.size()) < k) {
    double total = 0;
    for (size_t i = 0; i < members.size(); ++i) {
      const double d = hamming(members[i], centres.back().data());
      d2[i] = std::min(d2[i], d * d);
      total += d2[i];
    }
    if (total <= 0) break;
    double pick = uniform(rng) * total;
    size_t chosen = members.size() - 1;
    for (size_t i = 0; i < members.size(); ++i) {
      pick -= d2[i];
      if (pick <= 0) {
        chosen = i;
        break;
      }
    }
    std::memcpy(c.data(), members[chosen], 32);
    centres.push_back(c);
  }
  std::vector<int> assign(members.size(), 0);
  for (int it = 0; it < iterations; ++it) {
    if (stop && stop->load()) throw core::Interrupted("vocabulary training interrupted: no vocabulary written");
    bool changed = false;
    for (size_t i = 0; i < members.size(); ++i) {
      int best = 0, best_d = 257;
      for (size_t j = 0; j < centres.size(); ++j) {
        const int d = hamming(members[i], centres[j].data());
        if (d < best_d) best_d = d, best = static_cast<int>(j);
      }
      changed = changed || assign[i] != best;
      assign[i] = best;
    }
    // Bitwise majority of each cluster.
    std::vector<std::array<int, 256>> votes(centres.size());
    std::vector<int> counts(centres.size(), 0);
    for (auto& v : votes) v.fill(0);
    for (size_t i = 0; i < members.size(); ++i) {
      auto& v = votes[static_cast<size_t>(assign[i])];
      ++counts[static_cast<size_t>(assign[i])];
      for (int b = 0; b < 256; ++b) v[static_cast<size_t>(b)] += (members[i][b / 8] >> (b % 8)) & 1;
    }
    for (size_t j = 0; j < centres.size(); ++j) {
      if (counts[j] == 0) continue;
      centres[j].fill(0);
      for (int b = 0; b < 256; ++b)
        if (2 * votes[j][static_cast<size_t>(b)] > counts[j]) centres[j][static_cast<size_t>(b / 8)] |= static_cast<uint8_t>(1 << (b % 8));
    }
    if (!changed && it > 0) break;
  }
  std::vector<std::vector<const uint8_t*>> groups(centres.size());
  for (size_t i = 0; i < members.size(); ++i) groups[static_cast<size_t>(assign[i])].push_back(members[i]);
  for (size_t j = 0; j < centres.size(); ++j) {
    if (groups[j].empty()) continue;
    Node child;
    child.centre = centres[j];
    child.parent = node;
    child.level = level + 1;
    nodes_.push_back(child);
    const int id = static_cast<int>(nodes_.size()) - 1;
    nodes_[static_cast<size_t>(node)].children.push_back(id);
    cluster(id, groups[j], level + 1, rng, iterations, stop);
  }
}

Vocabulary Vocabulary::train(const std::vector<cv::Mat>& images, const VocabularyParams& p, const std::atomic<bool>* stop) {
  p.validate();
  Vocabulary v;
  v.branching_ = p.branching;
  v.depth_ = p.depth;
  size_t total = 0;
  for (const auto& m : images) total += static_cast<size_t>(m.rows);
  if (total == 0) throw core::InputError("vocabulary training: no descriptors");
  const size_t stride = std::max<size_t>(1, (total + static_cast<size_t>(p.max_descriptors) - 1) / static_cast<size_t>(p.max_descriptors));
  std::vector<const uint8_t*> all;
  size_t k = 0;
  for (const auto& m : images)
    for (int r = 0; r < m.rows; ++r, ++k)
      if (k % stride == 0) all.push_back(m.ptr<uint8_t>(r));
  v.nodes_.push_back(Node{});
  uint64_t rng = static_cast<uint64_t>(p.seed) * 0x9e3779b97f4a7c15ULL + 7;
  v.cluster(0, all, 0, rng, p.kmeans_iterations, stop);
  for (size_t i = 0; i < v.nodes_.size(); ++i)
    if (v.nodes_[i].children.empty() && i != 0) {
      v.nodes_[i].word = static_cast<int>(v.word_nodes_.size());
      v.word_nodes_.push_back(static_cast<int>(i));
    }
  // idf: log(N / n_i) over training images.
  std::vector<int> images_with(v.word_nodes_.size(), 0);
  for (const auto& m : images) {
    std::set<int> seen;
    for (int r = 0; r < m.rows; ++r) seen.insert(v.word(m.ptr<uint8_t>(r)));
    for (int w : seen) images_with[static_cast<size_t>(w)]++;
  }
  for (size_t w = 0; w < v.word_nodes_.size(); ++w)
    v.nodes_[static_cast<size_t>(v.word_nodes_[w])].idf =
        images_with[w] > 0 ? std::log(static_cast<double>(images.size()) / images_with[w]) : 0.0;
  return v;
}

int Vocabulary::leafOf(const uint8_t* d, int levels_up, int* node_at_level) const {
  int node = 0;
  const int target_level = std::max(0, depth_ - levels_up);
  if (node_at_level) *node_at_level = 0;
  while (!nodes_[static_cast<size_t>(node)].children.empty()) {
    int best = -1, best_d = 257;
    for (int c : nodes_[static_cast<size_t>(node)].children) {
      const int dist = hamming(d, nodes_[static_cast<size_t>(c)].centre.data());
      if (dist < best_d) best_d = dist, best = c;
    }
    node = best;
    if (node_at_level && nodes_[static_cast<size_t>(node)].level == target_level) *node_at_level = node;
  }
  return node;
}

int Vocabulary::word(const uint8_t* d) const { return nodes_[static_cast<size_t>(leafOf(d, 0, nullptr))].word; }

BowVector Vocabulary::transform(const cv::Mat& desc, FeatureVector* fv, int levels_up) const {
  BowVector v;
  if (fv) fv->clear();
  for (int r = 0; r < desc.rows; ++r) {
    int at_level = 0;
    const int leaf = leafOf(desc.ptr<uint8_t>(r), levels_up, fv ? &at_level : nullptr);
    const auto& n = nodes_[static_cast<size_t>(leaf)];
    if (n.word < 0) continue;
    v[n.word] += n.idf;
    if (fv) (*fv)[at_level].push_back(r);
  }
  double sum = 0;
  for (const auto& [w, x] : v) sum += std::abs(x);
  if (sum > 0)
    for (auto& [w, x] : v) x /= sum;
  return v;
}

double Vocabulary::score(const BowVector& a, const BowVector& b) {
  // 1 - 0.5 |a - b|_1 for L1-normalised vectors = 0.5 sum over shared words of
  // (|a| + |b| - |a - b|).
  double s = 0;
  auto i = a.begin(), j = b.begin();
  while (i != a.end() && j != b.end()) {
    if (i->first < j->first) ++i;
    else if (j->first < i->first) ++j;
    else {
      s += std::abs(i->second) + std::abs(j->second) - std::abs(i->second - j->second);
      ++i, ++j;
    }
  }
  return 0.5 * s;
}

uint64_t Vocabulary::fingerprint() const {
  uint64_t h = core::fnv1a64(&branching_, sizeof branching_);
  h = core::fnv1a64(&depth_, sizeof depth_, h);
  for (const Node& n : nodes_) {
    h = core::fnv1a64(n.centre.data(), n.centre.size(), h);
    for (int c : n.children) h = core::fnv1a64(&c, sizeof c, h);
    h = core::fnv1a64(&n.parent, sizeof n.parent, h);
    h = core::fnv1a64(&n.word, sizeof n.word, h);
    h = core::fnv1a64(&n.idf, sizeof n.idf, h);
  }
  return h;
}

void Vocabulary::save(const std::string& path) const {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw core::Error(path + ": cannot write vocabulary");
  out.write("ORBISVOC", 8);
  const int32_t header[4] = {1, branching_, depth_, static_cast<int32_t>(nodes_.size())};
  out.write(reinterpret_cast<const char*>(header), sizeof(header));
  for (const auto& n : nodes_) {
    const int32_t meta[3] = {n.parent, n.level, n.word};
    out.write(reinterpret_cast<const char*>(meta), sizeof(meta));
    out.write(reinterpret_cast<const char*>(&n.idf), sizeof(double));
    out.write(reinterpret_cast<const char*>(n.centre.data()), 32);
  }
}

Vocabulary Vocabulary::load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw core::InputError(path + ": cannot open vocabulary");
  char magic[8];
  in.read(magic, 8);
  if (!in || std::memcmp(magic, "ORBISVOC", 8) != 0) throw core::InputError(path + ": not an Orbis vocabulary (bad magic)");
  int32_t header[4];
  in.read(reinterpret_cast<char*>(header), sizeof(header));
  if (!in || header[0] != 1) throw core::InputError(path + ": unsupported vocabulary version");
  if (header[1] < 2 || header[1] > 64 || header[2] < 1 || header[2] > 8 || header[3] < 1 || header[3] > 50000000)
    throw core::InputError(path + ": corrupt vocabulary header");
  {
    // Each node is 52 bytes on disk: a node count the file cannot hold is corrupt, found before
    // allocating for it (a 24-byte file could otherwise ask for gigabytes).
    std::error_code ec;
    const auto bytes = std::filesystem::file_size(path, ec);
    const uint64_t needed = 24 + 52ULL * static_cast<uint64_t>(header[3]);
    if (!ec && bytes < needed)
      throw core::InputError(path + ": truncated vocabulary (" + std::to_string(header[3]) + " nodes need " + std::to_string(needed) +
                             " bytes, the file has " + std::to_string(bytes) + ")");
  }
  Vocabulary v;
  v.branching_ = header[1];
  v.depth_ = header[2];
  v.nodes_.resize(static_cast<size_t>(header[3]));
  for (size_t i = 0; i < v.nodes_.size(); ++i) {
    int32_t meta[3];
    in.read(reinterpret_cast<char*>(meta), sizeof(meta));
    in.read(reinterpret_cast<char*>(&v.nodes_[i].idf), sizeof(double));
    in.read(reinterpret_cast<char*>(v.nodes_[i].centre.data()), 32);
    if (!in) throw core::InputError(path + ": truncated vocabulary at node " + std::to_string(i));
    if (meta[0] >= static_cast<int32_t>(i) || (i > 0 && meta[0] < 0))
      throw core::InputError(path + ": corrupt vocabulary (node " + std::to_string(i) + " has an invalid parent)");
    v.nodes_[i].parent = meta[0];
    v.nodes_[i].level = meta[1];
    v.nodes_[i].word = meta[2];
    if (i > 0) v.nodes_[static_cast<size_t>(meta[0])].children.push_back(static_cast<int>(i));
  }
  for (size_t i = 0; i < v.nodes_.size(); ++i)
    if (v.nodes_[i].word >= 0) {
      if (static_cast<size_t>(v.nodes_[i].word) != v.word_nodes_.size())
        throw core::InputError(path + ": corrupt vocabulary (word ids out of order)");
      v.word_nodes_.push_back(static_cast<int>(i));
    }
  return v;
}

}  // namespace orbis::features
