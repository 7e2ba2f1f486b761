/** \file AppConfig.h
 * The configuration of one `orbis` run: the INI document (file + --set overrides) checked
 * against every section the program knows, and the effective config written beside results.
 */
#pragma once

#include <string>
#include <vector>

#include "orbis/core/Ini.h"
#include "orbis/core/Params.h"

namespace orbis::app {

/** The vocabulary in share/orbis/vocab that runs use unless [run] vocabulary_file says otherwise. */
std::string shippedVocabulary();

/** Every section of every module, in the order `config --defaults` prints them. */
core::ConfigSchema makeSchema();

class AppConfig {
 public:
  /** Loads `path` (may be empty: defaults only), applies `overrides` ("section.key=value"),
   * rejects unknown sections/keys and invalid values (ConfigError). */
  AppConfig(const std::string& path, const std::vector<std::string>& overrides);

  template <class P>
  P get() const {
    P p;
    p.loadAndValidate(doc_);
    return p;
  }
  /** All sections with effective values, commented. */
  std::string effectiveIni() const;
  /** Writes effectiveIni() to `path` (creating folders). */
  void writeEffective(const std::string& path) const;
  const core::IniDocument& document() const { return doc_; }

 private:
  core::IniDocument doc_;
  core::ConfigSchema schema_;
  std::string source_;
};

}  // namespace orbis::app
