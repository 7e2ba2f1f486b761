/** \file Bench.h
 * The benchmark cases of `orbis bench` (dataset x config), each a function that writes into a
 * work folder and returns its metrics with their targets. The app runs each case in a child
 * process (its own peak memory) and writes the tables; the definitions live here.
 *
 * Honest verdicts: a reduction target whose baseline is already zero (0 -> 0) is "n/a", not
 * met; a timing ratio comes from interleaved repeats (A, B, A, B, ...) and is reported as the
 * median with its spread (min and max over the repeats), since one pair on a loaded machine can
 * read anything.
 */
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace orbis::bench {

struct Metric {
  std::string name, unit;
  double value = 0;
  double target = 0;
  std::string comparison;        ///< "<=", ">=" or "" (no target)
  bool not_applicable = false;   ///< the target cannot be judged (a reduction from zero)
  bool hasTarget() const { return !comparison.empty(); }
  bool met() const {
    if (not_applicable || !hasTarget()) return true;
    return comparison == "<=" ? value <= target : value >= target;
  }
  /** "yes", "NO", "n/a", or "" without a target. */
  std::string verdict() const;
};

/** Reduction of `before` to `after` in percent, with a target; n/a when `before` is 0. */
Metric reduction(const std::string& name, double before, double after, double target_percent);

/** Median, min and max of values (the spread of repeated timings). */
struct Spread {
  double median = 0, min = 0, max = 0;
  size_t n = 0;
};
Spread spread(std::vector<double> values);

struct Options {
  std::string data_dir;      ///< Orbis's data folder (config/, vocab/, rawlogs/): core::dataDir()
  std::string datasets_dir;  ///< the real dataset extracts (../shared/datasets beside the sources)
  std::string vocabulary;    ///< the shipped vocabulary
  int repeats = 3;           ///< interleaved repeats for timing ratios
  std::string run_overrides; ///< INI text merged last into every run configuration (orbis bench --set)
};

struct Case {
  std::string name, description;
  std::function<std::vector<Metric>(const std::filesystem::path& work)> run;
};

/** Every case, in the order they run. */
std::vector<Case> cases(const Options& options);
/** Options from the data folder core::dataDir() finds, and the dataset extracts' folder. */
Options defaultOptions();

}  // namespace orbis::bench
