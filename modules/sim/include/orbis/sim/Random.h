/** \file Random.h
 * A small deterministic random generator (splitmix64 seeding a xoshiro256**), with its own
 * uniform and Gaussian draws: std::normal_distribution differs between standard libraries, and
 * the simulator must give byte-identical output for the same seed everywhere.
 */
#pragma once

#include <cmath>
#include <cstdint>

namespace orbis::sim {

class Random {
 public:
  explicit Random(uint64_t seed) { reseed(seed); }
  /** A generator for a sub-stream (e.g. one per frame) independent of the order of use. */
  static Random derived(uint64_t seed, uint64_t stream, uint64_t index = 0) {
    return Random(mix(seed ^ mix(stream * 0x9e3779b97f4a7c15ULL + index)));
  }
  void reseed(uint64_t seed) {
    uint64_t x = seed;
    for (auto& s : s_) s = splitmix(x);
    has_spare_ = false;
  }
  uint64_t next() {
    const uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  /** Uniform in [0, 1). */
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /** Uniform integer in [lo, hi]. */
  int uniformInt(int lo, int hi) {
    return lo + static_cast<int>(uniform() * (static_cast<double>(hi) - lo + 1));
  }
  /** Standard normal (Marsaglia polar method). */
  double gaussian() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u, v, s;
    do {
      u = 2.0 * uniform() - 1.0;
      v = 2.0 * uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * f;
    has_spare_ = true;
    return u * f;
  }
  double gaussian(double sigma) { return sigma * gaussian(); }

 private:
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  static uint64_t splitmix(uint64_t& x) {
    uint64_t z = (x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  static uint64_t mix(uint64_t x) { return splitmix(x); }
  uint64_t s_[4];
  double spare_ = 0;
  bool has_spare_ = false;
};

}  // namespace orbis::sim
