#include "orbis/io/Time.h"

#include <cmath>
#include <cstdio>
#include <ctime>

namespace orbis::io {
namespace {
// Days from 1970-01-01 to y-m-d in the proleptic Gregorian calendar (H. Hinnant's algorithm).
int64_t daysFromCivil(int64_t y, unsigned m, unsigned d) {
  y -= m <= 2;
  const int64_t era = (y >= 0 ? y : y - 399) / 400;
  const unsigned yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<int64_t>(doe) - 719468;
}

int64_t unixEpochTicks() {
  // MRPT's epoch is 1601-01-01; fromDouble(0) is the Unix epoch.
  return mrpt::Clock::fromDouble(0.0).time_since_epoch().count();
}
}  // namespace

mrpt::Clock::time_point fromUnixNanoseconds(int64_t ns) {
  const int64_t ticks = (ns >= 0 ? (ns + 50) / 100 : (ns - 50) / 100);
  return mrpt::Clock::time_point(mrpt::Clock::duration(unixEpochTicks() + ticks));
}

mrpt::Clock::time_point fromUnixSeconds(double seconds) {
  const int64_t ticks = static_cast<int64_t>(std::llround(seconds * 1e7));
  return mrpt::Clock::time_point(mrpt::Clock::duration(unixEpochTicks() + ticks));
}

double toUnixSeconds(mrpt::Clock::time_point t) {
  const int64_t ticks = t.time_since_epoch().count() - unixEpochTicks();
  const int64_t whole = ticks / 10000000;
  const int64_t frac = ticks % 10000000;
  return static_cast<double>(whole) + static_cast<double>(frac) * 1e-7;
}

static bool parseDateTime(const char* fmt, const std::string& text, int64_t& unix_ns) {
  int y = 0, mo = 0, d = 0, h = 0, mi = 0;
  double s = 0;
  int consumed = 0;
  if (std::sscanf(text.c_str(), fmt, &y, &mo, &d, &h, &mi, &s, &consumed) != 6) return false;
  if (mo < 1 || mo > 12 || d < 1 || d > 31 || h < 0 || h > 23 || mi < 0 || mi > 59 || s < 0 ||
      s >= 61)
    return false;
  const int64_t days = daysFromCivil(y, static_cast<unsigned>(mo), static_cast<unsigned>(d));
  // Split the seconds so that nanoseconds survive (KITTI has 9 decimals).
  const double whole_s = std::floor(s);
  int64_t ns_part = 0;
  const std::string::size_type dot = text.find('.', text.rfind(':') == std::string::npos
                                                        ? 0
                                                        : text.rfind(':'));
  if (dot != std::string::npos) {
    std::string digits;
    for (size_t i = dot + 1; i < text.size() && std::isdigit(static_cast<unsigned char>(text[i]));
         ++i)
      digits += text[i];
    digits = digits.substr(0, 9);
    while (digits.size() < 9) digits += '0';
    ns_part = std::stoll(digits);
  }
  unix_ns = ((days * 24 + h) * 60 + mi) * 60 * 1000000000LL +
            static_cast<int64_t>(whole_s) * 1000000000LL + ns_part;
  return true;
}

bool parseDateTimeUtc(const std::string& text, int64_t& unix_ns) {
  return parseDateTime("%d-%d-%d %d:%d:%lf%n", text, unix_ns);
}

bool parseExifDateTime(const std::string& text, int64_t& unix_ns) {
  return parseDateTime("%d:%d:%d %d:%d:%lf%n", text, unix_ns);
}

}  // namespace orbis::io
