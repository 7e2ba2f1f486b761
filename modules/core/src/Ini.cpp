#include "orbis/core/Ini.h"

#include <mrpt/config/config_parser.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"

namespace fs = std::filesystem;

namespace orbis::core {
namespace {

struct SourceLine {
  std::string text;
  std::string file;
  int line = 0;
};

std::string readWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": cannot open config file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void expandIncludes(const std::string& text, const std::string& file, const fs::path& base_dir,
                    std::vector<std::string>& stack, std::vector<SourceLine>& out) {
  if (stack.size() > 16) throw ConfigError(where(file, 0) + ": @include nested too deeply");
  constexpr size_t kMaxBytes = 1 << 20;
  if (text.size() > kMaxBytes)
    throw ConfigError(file + ": " + std::to_string(text.size()) + " bytes is not a config file (the limit is 1 MiB)");
  if (const size_t nul = text.find('\0'); nul != std::string::npos)
    throw ConfigError(file + ": binary data (a NUL byte at offset " + std::to_string(nul) + "), not a text config file");
  // A UTF-8 byte-order mark (Windows editors write one) is not part of the first line.
  const bool bom = text.size() >= 3 && text.compare(0, 3, "\xEF\xBB\xBF") == 0;
  std::istringstream in(bom ? text.substr(3) : text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string t = trim(line);
    if (startsWith(t, "@include")) {
      std::string target = trim(t.substr(8));
      if (target.size() >= 2 && (target.front() == '"' || target.front() == '\''))
        target = target.substr(1, target.size() - 2);
      if (target.empty()) throw ConfigError(where(file, number) + ": @include without a file name");
      fs::path p(target);
      if (p.is_relative()) p = base_dir / p;
      const std::string canonical = fs::weakly_canonical(p).string();
      for (const auto& s : stack)
        if (s == canonical)
          throw ConfigError(where(file, number) + ": @include cycle through '" + target + "'");
      if (!fs::exists(p))
        throw ConfigError(where(file, number) + ": @include file not found: " + p.string());
      stack.push_back(canonical);
      expandIncludes(readWholeFile(p.string()), p.string(), p.parent_path(), stack, out);
      stack.pop_back();
      out.push_back({"", file, number});  // keep the line so numbering stays aligned
      continue;
    }
    out.push_back({line, file, number});
  }
}

/** A piece of the input fit for an error message: at most 60 characters, control and non-ASCII
 * bytes escaped (binary input is not echoed whole). */
std::string excerpt(const std::string& text) {
  std::string out;
  for (size_t i = 0; i < text.size() && out.size() < 60; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char hex[8];
      std::snprintf(hex, sizeof(hex), "\\x%02x", c);
      out += hex;
    }
  }
  if (out.size() >= 60 && text.size() > 60) out += "...";
  return out;
}

/** Removes a trailing comment: `;` or `#` anywhere after whitespace, `//` after whitespace. */
std::string stripComment(const std::string& value) {
  for (size_t i = 0; i < value.size(); ++i) {
    const bool after_space = (i == 0) || std::isspace(static_cast<unsigned char>(value[i - 1]));
    if (!after_space) continue;
    if (value[i] == ';' || value[i] == '#') return trim(value.substr(0, i));
    if (value[i] == '/' && i + 1 < value.size() && value[i + 1] == '/')
      return trim(value.substr(0, i));
  }
  return trim(value);
}

}  // namespace

const IniEntry* IniSection::find(const std::string& key) const {
  for (const auto& e : entries)
    if (e.key == key) return &e;
  return nullptr;
}

IniDocument IniDocument::loadFile(const std::string& path) {
  if (!fs::exists(path)) throw ConfigError(path + ": config file not found");
  const fs::path p(path);
  return parse(readWholeFile(path), path, p.has_parent_path() ? p.parent_path().string() : ".");
}

IniDocument IniDocument::parse(const std::string& text, const std::string& source_name,
                               const std::string& base_dir) {
  std::vector<SourceLine> lines;
  std::vector<std::string> stack{source_name};
  expandIncludes(text, source_name, base_dir, stack, lines);

  // MRPT's preprocessor on the expanded text; it keeps one output line per input line.
  std::string joined;
  for (const auto& l : lines) joined += l.text + "\n";
  std::string processed;
  try {
    processed = mrpt::config::config_parser(joined);
  } catch (const std::exception& e) {
    throw ConfigError(source_name + ": config preprocessor failed: " + std::string(e.what()));
  }
  std::vector<std::string> out_lines = split(processed, "\n");
  const bool aligned = out_lines.size() >= lines.size();

  IniDocument doc;
  IniSection* current = nullptr;
  for (size_t i = 0; i < out_lines.size(); ++i) {
    const std::string file = aligned && i < lines.size() ? lines[i].file : source_name;
    const int number = aligned && i < lines.size() ? lines[i].line : 0;
    const std::string t = trim(out_lines[i]);
    if (t.empty() || t[0] == ';' || t[0] == '#' || startsWith(t, "//")) continue;
    if (t[0] == '[') {
      const size_t close = t.find(']');
      if (close == std::string::npos)
        throw ConfigError(where(file, number) + ": section header without ']': " + excerpt(t));
      const std::string name = trim(t.substr(1, close - 1));
      if (name.empty()) throw ConfigError(where(file, number) + ": empty section name");
      current = &doc.sectionForWrite(name);
      if (current->line == 0) {
        current->file = file;
        current->line = number;
      }
      continue;
    }
    const size_t eq = t.find('=');
    if (eq == std::string::npos)
      throw ConfigError(where(file, number) + ": expected 'key = value', got: " + excerpt(t));
    const std::string key = trim(t.substr(0, eq));
    if (key.empty()) throw ConfigError(where(file, number) + ": missing key before '='");
    if (!current)
      throw ConfigError(where(file, number) + ": key '" + excerpt(key) + "' outside of any [section]");
    IniEntry entry{key, stripComment(t.substr(eq + 1)), file, number};
    bool replaced = false;
    for (auto& e : current->entries)
      if (e.key == key) {
        // The same key twice in one file is a mistake (MRPT would take the last one silently);
        // a file may override what it @included.
        if (e.file == file && number > 0)
          throw ConfigError(where(file, number) + ": [" + current->name + "] " + key + " is set twice (first at line " +
                            std::to_string(e.line) + "); set each key once");
        e = entry;
        replaced = true;
      }
    if (!replaced) current->entries.push_back(entry);
  }
  return doc;
}

const IniSection* IniDocument::section(const std::string& name) const {
  for (const auto& s : sections_)
    if (s.name == name) return &s;
  return nullptr;
}

IniSection& IniDocument::sectionForWrite(const std::string& name) {
  for (auto& s : sections_)
    if (s.name == name) return s;
  sections_.push_back(IniSection{name, "", 0, {}});
  return sections_.back();
}

void IniDocument::set(const std::string& section, const std::string& key,
                      const std::string& value) {
  IniSection& s = sectionForWrite(section);
  for (auto& e : s.entries)
    if (e.key == key) {
      e.value = value;
      e.file = "<command line>";
      e.line = 0;
      return;
    }
  s.entries.push_back(IniEntry{key, value, "<command line>", 0});
}

void IniDocument::merge(const IniDocument& other) {
  for (const auto& os : other.sections_) {
    IniSection& s = sectionForWrite(os.name);
    if (s.line == 0) {
      s.file = os.file;
      s.line = os.line;
    }
    for (const auto& oe : os.entries) {
      bool replaced = false;
      for (auto& e : s.entries)
        if (e.key == oe.key) {
          e = oe;
          replaced = true;
        }
      if (!replaced) s.entries.push_back(oe);
    }
  }
}

}  // namespace orbis::core
