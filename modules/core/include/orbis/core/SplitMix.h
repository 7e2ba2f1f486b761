/** \file SplitMix.h
 * splitmix64: a fixed, documented sequence of 64-bit values for deterministic seeding and
 * sampling (BRIEF pattern, k-means++), identical on every platform.
 */
#pragma once

#include <cstdint>

namespace orbis::core {

inline uint64_t splitMix64(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

/** Uniform in [0, 1) from the next value. */
inline double splitMixUniform(uint64_t& state) { return static_cast<double>(splitMix64(state) >> 11) * 0x1.0p-53; }

}  // namespace orbis::core
