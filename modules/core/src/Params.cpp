#include "orbis/core/Params.h"

#include <cmath>
#include <sstream>

#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"

namespace orbis::core {

ParamTable& ParamTable::push(const std::string& key, Kind kind, void* target,
                             const std::string& comment) {
  for (const auto& s : specs_)
    if (s.key == key) throw Error("internal: parameter '" + key + "' declared twice");
  Spec spec;
  spec.key = key;
  spec.kind = kind;
  spec.target = target;
  spec.comment = comment;
  specs_.push_back(spec);
  return *this;
}

ParamTable& ParamTable::add(const std::string& key, double& value, const std::string& comment) {
  return push(key, Kind::Double, &value, comment);
}
ParamTable& ParamTable::add(const std::string& key, int& value, const std::string& comment) {
  return push(key, Kind::Int, &value, comment);
}
ParamTable& ParamTable::add(const std::string& key, bool& value, const std::string& comment) {
  return push(key, Kind::Bool, &value, comment);
}
ParamTable& ParamTable::add(const std::string& key, std::string& value,
                            const std::string& comment) {
  return push(key, Kind::String, &value, comment);
}

ParamTable& ParamTable::min(double bound, bool inclusive) {
  specs_.back().has_min = true;
  specs_.back().min = bound;
  specs_.back().min_inclusive = inclusive;
  return *this;
}
ParamTable& ParamTable::max(double bound, bool inclusive) {
  specs_.back().has_max = true;
  specs_.back().max = bound;
  specs_.back().max_inclusive = inclusive;
  return *this;
}
ParamTable& ParamTable::oneOf(std::vector<std::string> choices) {
  specs_.back().choices = std::move(choices);
  return *this;
}

const ParamTable::Spec* ParamTable::find(const std::string& key) const {
  for (const auto& s : specs_)
    if (s.key == key) return &s;
  return nullptr;
}

std::string ParamTable::valueText(const Spec& spec) {
  switch (spec.kind) {
    case Kind::Double:
      return formatDouble(*static_cast<double*>(spec.target));
    case Kind::Int:
      return std::to_string(*static_cast<int*>(spec.target));
    case Kind::Bool:
      return *static_cast<bool*>(spec.target) ? "true" : "false";
    case Kind::String:
      return *static_cast<std::string*>(spec.target);
  }
  return "";
}

ParamTable Params::table() const {
  ParamTable t;
  // describe() only binds references; the const_cast lets const methods read through them.
  const_cast<Params*>(this)->describe(t);
  return t;
}

std::vector<std::string> Params::keys() const {
  std::vector<std::string> out;
  for (const auto& s : table().specs()) out.push_back(s.key);
  return out;
}

std::string Params::describeKey(const std::string& key) const {
  for (const auto& o : origins_)
    if (o.key == key && !o.file.empty()) return where(o.file, o.line) + ": ";
  return "";
}

void Params::load(const IniDocument& doc) {
  if (const IniSection* s = doc.section(section())) loadSection(*s);
}

void Params::loadAndValidate(const IniDocument& doc) {
  load(doc);
  validate();
}

void Params::loadSection(const IniSection& sec) {
  ParamTable t;
  describe(t);
  std::vector<std::string> names;
  for (const auto& s : t.specs()) names.push_back(s.key);
  for (const auto& e : sec.entries) {
    const std::string at = where(e.file, e.line);
    const std::string prefix = (at.empty() ? "" : at + ": ") + "[" + sec.name + "] ";
    const ParamTable::Spec* spec = t.find(e.key);
    if (!spec)
      throw ConfigError(prefix + "unknown key '" + e.key + "'" + didYouMean(e.key, names));
    switch (spec->kind) {
      case ParamTable::Kind::Double: {
        auto v = parseDouble(e.value);
        if (!v || std::isnan(*v))
          throw ConfigError(prefix + e.key + " = '" + e.value + "': not a number");
        *static_cast<double*>(spec->target) = *v;
        break;
      }
      case ParamTable::Kind::Int: {
        auto v = parseInt(e.value);
        if (!v || *v < INT32_MIN || *v > INT32_MAX)
          throw ConfigError(prefix + e.key + " = '" + e.value + "': not an integer");
        *static_cast<int*>(spec->target) = static_cast<int>(*v);
        break;
      }
      case ParamTable::Kind::Bool: {
        auto v = parseBool(e.value);
        if (!v)
          throw ConfigError(prefix + e.key + " = '" + e.value +
                            "': not a boolean (true/false, yes/no, on/off, 1/0)");
        *static_cast<bool*>(spec->target) = *v;
        break;
      }
      case ParamTable::Kind::String:
        *static_cast<std::string*>(spec->target) = e.value;
        break;
    }
    bool found = false;
    for (auto& o : origins_)
      if (o.key == e.key) {
        o.file = e.file;
        o.line = e.line;
        found = true;
      }
    if (!found) origins_.push_back({e.key, e.file, e.line});
  }
}

bool Params::isValid(std::string* error) const {
  std::vector<std::string> problems;
  const ParamTable t = table();
  for (const auto& s : t.specs()) {
    const std::string value = ParamTable::valueText(s);
    const std::string head = describeKey(s.key) + "[" + section() + "] " + s.key + " = " + value;
    if (s.kind == ParamTable::Kind::Double || s.kind == ParamTable::Kind::Int) {
      const double v = s.kind == ParamTable::Kind::Double ? *static_cast<double*>(s.target)
                                                          : *static_cast<int*>(s.target);
      // Infinity is never a setting (a bound that is only a minimum is not an invitation).
      if (s.kind == ParamTable::Kind::Double && !std::isfinite(v)) {
        problems.push_back(head + ": must be finite");
        continue;
      }
      if (s.has_min && (s.min_inclusive ? v < s.min : v <= s.min))
        problems.push_back(head + ": must be " + (s.min_inclusive ? ">= " : "> ") +
                           formatDouble(s.min));
      if (s.has_max && (s.max_inclusive ? v > s.max : v >= s.max))
        problems.push_back(head + ": must be " + (s.max_inclusive ? "<= " : "< ") +
                           formatDouble(s.max));
    }
    if (s.kind == ParamTable::Kind::String && !s.choices.empty()) {
      bool ok = false;
      for (const auto& c : s.choices) ok = ok || c == value;
      if (!ok) {
        std::string list;
        for (const auto& c : s.choices) list += (list.empty() ? "" : ", ") + c;
        problems.push_back(head + ": must be one of {" + list + "}" + didYouMean(value, s.choices));
      }
    }
  }
  std::vector<std::string> extra;
  checkConsistency(extra);
  for (const auto& e : extra) problems.push_back("[" + section() + "] " + e);
  if (error) {
    error->clear();
    for (const auto& p : problems) *error += (error->empty() ? "" : "\n") + p;
  }
  return problems.empty();
}

void Params::validate() const {
  std::string error;
  if (!isValid(&error)) throw ConfigError(error);
}

std::string Params::toIni() const {
  std::ostringstream out;
  const ParamTable t = table();
  out << "[" << section() << "]\n";
  if (!description().empty()) out << "; " << description() << "\n";
  for (const auto& s : t.specs()) {
    std::string bounds;
    if (s.has_min) bounds += std::string(s.min_inclusive ? ">= " : "> ") + formatDouble(s.min);
    if (s.has_max)
      bounds += (bounds.empty() ? "" : ", ") + std::string(s.max_inclusive ? "<= " : "< ") +
                formatDouble(s.max);
    if (!s.choices.empty()) {
      bounds += "one of:";
      for (const auto& c : s.choices) bounds += " " + c;
    }
    out << "; " << s.comment;
    if (!bounds.empty()) out << " [" << bounds << "]";
    out << "\n" << s.key << " = " << ParamTable::valueText(s) << "\n";
  }
  return out.str();
}

void ConfigSchema::add(std::unique_ptr<Params> prototype) {
  for (const auto& p : prototypes_)
    if (p->section() == prototype->section())
      throw Error("internal: config section [" + prototype->section() + "] registered twice");
  prototypes_.push_back(std::move(prototype));
}

std::vector<std::string> ConfigSchema::sectionNames() const {
  std::vector<std::string> out;
  for (const auto& p : prototypes_) out.push_back(p->section());
  return out;
}

const Params* ConfigSchema::find(const std::string& section) const {
  for (const auto& p : prototypes_)
    if (p->section() == section) return p.get();
  return nullptr;
}

void ConfigSchema::checkSections(const IniDocument& doc) const {
  const auto names = sectionNames();
  for (const auto& s : doc.sections())
    if (!find(s.name)) {
      const std::string at = where(s.file, s.line);
      throw ConfigError((at.empty() ? "" : at + ": ") + "unknown section [" + s.name + "]" +
                        didYouMean(s.name, names));
    }
}

void ConfigSchema::checkDocument(const IniDocument& doc) const {
  checkSections(doc);
  std::string all;
  for (const auto& s : doc.sections()) {
    auto fresh = find(s.name)->cloneDefaults();
    try {
      fresh->loadSection(s);
      std::string err;
      if (!fresh->isValid(&err)) all += (all.empty() ? "" : "\n") + err;
    } catch (const ConfigError& e) {
      all += (all.empty() ? "" : "\n") + std::string(e.what());
    }
  }
  if (!all.empty()) throw ConfigError(all);
}

std::string ConfigSchema::defaultsIni(const std::string& only) const {
  if (!only.empty() && !find(only))
    throw ConfigError("unknown section [" + only + "]" + didYouMean(only, sectionNames()));
  std::string out;
  for (const auto& p : prototypes_) {
    if (!only.empty() && p->section() != only) continue;
    auto fresh = p->cloneDefaults();
    out += (out.empty() ? "" : "\n") + fresh->toIni();
  }
  return out;
}

}  // namespace orbis::core
