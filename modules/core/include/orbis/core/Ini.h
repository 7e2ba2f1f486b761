/** \file Ini.h
 * An INI document that remembers where every key came from (file and line) and keeps sections in
 * file order. Loading follows MRPT's config syntax: `@include other.ini` (resolved relative to the
 * including file), then MRPT's own preprocessor (`@define`, `${var}`, `$env{VAR}`, `$eval{}`).
 * Trailing `; comment`, `# comment` and `// comment` are stripped from values (MRPT keeps them).
 */
#pragma once

#include <map>
#include <string>
#include <vector>

namespace orbis::core {

struct IniEntry {
  std::string key;
  std::string value;
  std::string file;  ///< file the key was read from ("" when set programmatically)
  int line = 0;      ///< 1-based line in `file`, 0 when unknown
};

struct IniSection {
  std::string name;
  std::string file;
  int line = 0;
  std::vector<IniEntry> entries;

  const IniEntry* find(const std::string& key) const;
};

class IniDocument {
 public:
  /** Reads a file; throws ConfigError (with file:line) on syntax errors and include cycles. */
  static IniDocument loadFile(const std::string& path);
  /** Parses text; `source_name` is used in messages. Includes resolve relative to `base_dir`. */
  static IniDocument parse(const std::string& text, const std::string& source_name,
                           const std::string& base_dir = ".");

  const std::vector<IniSection>& sections() const { return sections_; }
  const IniSection* section(const std::string& name) const;
  /** Sets (or adds) a value; used for command-line overrides. */
  void set(const std::string& section, const std::string& key, const std::string& value);
  /** Appends all sections/keys of `other`, its values overriding ours. */
  void merge(const IniDocument& other);

 private:
  IniSection& sectionForWrite(const std::string& name);
  std::vector<IniSection> sections_;
};

}  // namespace orbis::core
