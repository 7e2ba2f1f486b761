/** \file Strings.h
 * Small string helpers shared by parsers: trimming, splitting, strict number parsing and the
 * edit distance behind "did you mean" suggestions.
 */
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace orbis::core {

std::string trim(std::string_view s);
std::string toLower(std::string_view s);
bool startsWith(std::string_view s, std::string_view prefix);
bool endsWith(std::string_view s, std::string_view suffix);

/** Splits on any of the delimiter characters; empty fields are kept unless skip_empty. */
std::vector<std::string> split(std::string_view s, std::string_view delimiters,
                               bool skip_empty = false);

/** Parses the whole string as a finite-or-not double; nullopt on any trailing garbage. */
std::optional<double> parseDouble(std::string_view s);
/** Parses the whole string as a base-10 signed integer; nullopt on garbage or overflow. */
std::optional<long long> parseInt(std::string_view s);
/** Accepts true/false, yes/no, on/off, 1/0 (case-insensitive). */
std::optional<bool> parseBool(std::string_view s);

/** Levenshtein distance. */
size_t editDistance(std::string_view a, std::string_view b);

/** The candidate closest to `word` if it is close enough to be a plausible typo, else "". */
std::string closestMatch(const std::string& word, const std::vector<std::string>& candidates);

/** " (did you mean 'x'?)" or "" when there is no plausible match. */
std::string didYouMean(const std::string& word, const std::vector<std::string>& candidates);

/** `s` with & < > " as XML/HTML entities (KML names, HTML reports). */
std::string xmlEscape(const std::string& s);

/** Formats a double with up to 17 significant digits, shortest round-trip form. */
std::string formatDouble(double v);

}  // namespace orbis::core
