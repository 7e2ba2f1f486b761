/** \file Params.h
 * Parameter structs: in-class defaults, units in key names, loaded from one INI section, written
 * back with a comment per key, validated as a whole (Ceres-style IsValid) with messages that name
 * section, key, value and bound. Unknown keys are errors with a did-you-mean suggestion.
 *
 * A struct derives from Params and binds its members in describe():
 * \code
 *   struct GapParams : orbis::core::Params {
 *     double gap_factor = 3.0;
 *     std::string section() const override { return "inspect"; }
 *     void describe(orbis::core::ParamTable& t) override {
 *       t.add("gap_factor", gap_factor, "gap = period longer than this times the median").min(1.0);
 *     }
 *   };
 * \endcode
 */
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "orbis/core/Ini.h"

namespace orbis::core {

/** The list of a struct's parameters, bound to its members by reference. */
class ParamTable {
 public:
  enum class Kind { Double, Int, Bool, String };
  struct Spec {
    std::string key;
    std::string comment;
    Kind kind = Kind::Double;
    void* target = nullptr;
    bool has_min = false, has_max = false;
    bool min_inclusive = true, max_inclusive = true;
    double min = 0.0, max = 0.0;
    std::vector<std::string> choices;  ///< for strings: allowed values (empty = any)
  };

  ParamTable& add(const std::string& key, double& value, const std::string& comment);
  ParamTable& add(const std::string& key, int& value, const std::string& comment);
  ParamTable& add(const std::string& key, bool& value, const std::string& comment);
  ParamTable& add(const std::string& key, std::string& value, const std::string& comment);

  /** Bounds and choices apply to the parameter added last. */
  ParamTable& min(double bound, bool inclusive = true);
  ParamTable& max(double bound, bool inclusive = true);
  ParamTable& range(double lo, double hi) { return min(lo).max(hi); }
  ParamTable& oneOf(std::vector<std::string> choices);

  const std::vector<Spec>& specs() const { return specs_; }
  const Spec* find(const std::string& key) const;
  static std::string valueText(const Spec& spec);

 private:
  ParamTable& push(const std::string& key, Kind kind, void* target, const std::string& comment);
  std::vector<Spec> specs_;
};

/** Base of every module's parameter struct. */
class Params {
 public:
  virtual ~Params() = default;
  /** INI section name, e.g. "sensors". */
  virtual std::string section() const = 0;
  /** One line describing the section (written above it). */
  virtual std::string description() const { return ""; }
  /** Binds every member to a key. Called on a temporary table; must not change values. */
  virtual void describe(ParamTable& table) = 0;
  /** Cross-key checks beyond per-key bounds; append one message per problem. */
  virtual void checkConsistency(std::vector<std::string>& problems) const { (void)problems; }
  /** A fresh default-valued copy of the same struct type. */
  virtual std::unique_ptr<Params> cloneDefaults() const = 0;

  /** Loads our section from `doc` if present (absent: defaults stay). Unknown keys and unparsable
   * values throw ConfigError naming file:line, section and key. Does not validate bounds. */
  void load(const IniDocument& doc);
  void loadSection(const IniSection& section);
  /** Loads then validates. */
  void loadAndValidate(const IniDocument& doc);

  /** The section as INI text with a comment per key (and the bounds). */
  std::string toIni() const;
  /** Whole-struct validation; on failure `error` lists every problem, one per line. */
  bool isValid(std::string* error) const;
  /** Throws ConfigError with isValid()'s message. */
  void validate() const;
  std::vector<std::string> keys() const;

 protected:
  ParamTable table() const;

 private:
  struct Origin {
    std::string key, file;
    int line = 0;
  };
  std::string describeKey(const std::string& key) const;
  std::vector<Origin> origins_;
};

/** Helper so each struct need not write cloneDefaults(). */
template <class Derived>
class ParamsBase : public Params {
 public:
  std::unique_ptr<Params> cloneDefaults() const override { return std::make_unique<Derived>(); }
};

/** All sections a program knows; used for the unknown-section check and `config --defaults`. */
class ConfigSchema {
 public:
  void add(std::unique_ptr<Params> prototype);
  template <class P>
  void add() {
    add(std::make_unique<P>());
  }
  std::vector<std::string> sectionNames() const;
  const Params* find(const std::string& section) const;
  /** Throws ConfigError for a section of `doc` no struct owns (with did-you-mean). */
  void checkSections(const IniDocument& doc) const;
  /** Loads and validates every section of `doc` into fresh structs, reporting all errors. */
  void checkDocument(const IniDocument& doc) const;
  /** Defaults as commented INI (one section, or all when `only` is empty). */
  std::string defaultsIni(const std::string& only = "") const;

 private:
  std::vector<std::unique_ptr<Params>> prototypes_;
};

}  // namespace orbis::core
