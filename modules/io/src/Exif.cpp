#include "orbis/io/Exif.h"

#include <libexif/exif-data.h>

#include <cmath>
#include <filesystem>
#include <memory>

#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"

namespace orbis::io {
namespace {

struct ExifDataDeleter {
  void operator()(ExifData* d) const { exif_data_unref(d); }
};

ExifEntry* find(ExifData* data, ExifIfd ifd, ExifTag tag) {
  return exif_content_get_entry(data->ifd[ifd], tag);
}

std::optional<double> rational(ExifEntry* e, ExifByteOrder order, unsigned index = 0) {
  if (!e || e->components <= index) return std::nullopt;
  if (e->format == EXIF_FORMAT_RATIONAL) {
    const ExifRational r = exif_get_rational(e->data + 8 * index, order);
    if (r.denominator == 0) return std::nullopt;
    return static_cast<double>(r.numerator) / r.denominator;
  }
  if (e->format == EXIF_FORMAT_SRATIONAL) {
    const ExifSRational r = exif_get_srational(e->data + 8 * index, order);
    if (r.denominator == 0) return std::nullopt;
    return static_cast<double>(r.numerator) / r.denominator;
  }
  return std::nullopt;
}

std::optional<int> integer(ExifEntry* e, ExifByteOrder order) {
  if (!e || e->components < 1) return std::nullopt;
  switch (e->format) {
    case EXIF_FORMAT_SHORT:
      return exif_get_short(e->data, order);
    case EXIF_FORMAT_LONG:
      return static_cast<int>(exif_get_long(e->data, order));
    case EXIF_FORMAT_SLONG:
      return exif_get_slong(e->data, order);
    default:
      return std::nullopt;
  }
}

std::string text(ExifEntry* e) {
  if (!e || e->format != EXIF_FORMAT_ASCII || !e->data) return "";
  std::string s(reinterpret_cast<const char*>(e->data), e->size);
  while (!s.empty() && (s.back() == '\0' || s.back() == ' ')) s.pop_back();
  return core::trim(s);
}

std::optional<double> degrees(ExifEntry* e, ExifByteOrder order) {
  auto d = rational(e, order, 0), m = rational(e, order, 1), s = rational(e, order, 2);
  if (!d || !m || !s) return std::nullopt;
  return *d + *m / 60.0 + *s / 3600.0;
}

}  // namespace

ExifInfo readExif(const std::string& path) {
  if (!std::filesystem::exists(path)) throw core::InputError(path + ": image not found");
  std::unique_ptr<ExifData, ExifDataDeleter> data(exif_data_new_from_file(path.c_str()));
  ExifInfo info;
  if (!data) return info;
  const ExifByteOrder order = exif_data_get_byte_order(data.get());
  ExifData* d = data.get();

  auto lat = degrees(find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_LATITUDE)), order);
  auto lon = degrees(find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_LONGITUDE)), order);
  const std::string lat_ref =
      text(find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_LATITUDE_REF)));
  const std::string lon_ref =
      text(find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_LONGITUDE_REF)));
  if (lat && lon) {
    info.latitude_deg = (lat_ref == "S") ? -*lat : *lat;
    info.longitude_deg = (lon_ref == "W") ? -*lon : *lon;
  }
  if (auto alt = rational(find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_ALTITUDE)), order)) {
    ExifEntry* ref = find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_ALTITUDE_REF));
    const bool below = ref && ref->components >= 1 && ref->data && ref->data[0] == 1;
    info.altitude_m = below ? -*alt : *alt;
  }
  info.gps_date = text(find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_DATE_STAMP)));
  {
    ExifEntry* ts = find(d, EXIF_IFD_GPS, static_cast<ExifTag>(EXIF_TAG_GPS_TIME_STAMP));
    auto h = rational(ts, order, 0), m = rational(ts, order, 1), s = rational(ts, order, 2);
    if (h && m && s) info.gps_time_of_day_s = *h * 3600 + *m * 60 + *s;
  }
  info.date_time_original = text(find(d, EXIF_IFD_EXIF, EXIF_TAG_DATE_TIME_ORIGINAL));
  if (info.date_time_original.empty())
    info.date_time_original = text(find(d, EXIF_IFD_0, EXIF_TAG_DATE_TIME));
  info.focal_length_mm = rational(find(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH), order);
  if (auto f35 = integer(find(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM), order);
      f35 && *f35 > 0)
    info.focal_length_35mm = *f35;
  info.focal_plane_x_resolution =
      rational(find(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION), order);
  if (auto u = integer(find(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT), order))
    info.focal_plane_resolution_unit = *u;
  info.pixel_x_dimension = integer(find(d, EXIF_IFD_EXIF, EXIF_TAG_PIXEL_X_DIMENSION), order);
  info.pixel_y_dimension = integer(find(d, EXIF_IFD_EXIF, EXIF_TAG_PIXEL_Y_DIMENSION), order);
  info.make = text(find(d, EXIF_IFD_0, EXIF_TAG_MAKE));
  info.model = text(find(d, EXIF_IFD_0, EXIF_TAG_MODEL));
  return info;
}

}  // namespace orbis::io
