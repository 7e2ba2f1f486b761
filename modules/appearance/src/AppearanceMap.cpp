#include "orbis/appearance/AppearanceMap.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>

#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Exif.h"
#include "orbis/io/LocalFrame.h"

namespace fs = std::filesystem;

namespace orbis::appearance {

namespace {

constexpr char kMagic[8] = {'O', 'R', 'B', 'I', 'S', 'A', 'P', 'P'};
constexpr size_t kHeaderBytes = 8 + 4 + 4 + 8 + 8;

bool isImageName(const fs::path& p) {
  const std::string e = core::toLower(p.extension().string());
  return e == ".jpg" || e == ".jpeg" || e == ".png";
}

std::vector<GeoImage> readCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw core::InputError(path + ": cannot open");
  const fs::path base = fs::path(path).parent_path();
  std::vector<GeoImage> out;
  std::string line;
  int line_no = 0;
  // Columns by name when the first row is a header, else image,lat,lon[,heading].
  int c_img = 0, c_lat = 1, c_lon = 2, c_alt = -1, c_head = 3;
  bool header_done = false;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line_no == 1 && line.size() >= 3 && static_cast<unsigned char>(line[0]) == 0xEF) line = line.substr(3);  // UTF-8 BOM
    const std::string t = core::trim(line);
    if (t.empty() || t[0] == '#') continue;
    std::vector<std::string> f = core::split(t, ",");
    for (auto& s : f) s = core::trim(s);
    if (!header_done) {
      header_done = true;
      if (f.size() >= 3 && !core::parseDouble(f[1])) {
        c_img = c_lat = c_lon = c_alt = c_head = -1;
        for (size_t i = 0; i < f.size(); ++i) {
          const std::string k = core::toLower(f[i]);
          if (k == "file" || k == "image" || k == "filename" || k == "path") c_img = static_cast<int>(i);
          else if (k == "lat" || k == "latitude" || k == "latitude_deg") c_lat = static_cast<int>(i);
          else if (k == "lon" || k == "lng" || k == "longitude" || k == "longitude_deg") c_lon = static_cast<int>(i);
          else if (k == "alt" || k == "altitude" || k == "altitude_m") c_alt = static_cast<int>(i);
          else if (k == "heading" || k == "heading_deg" || k == "yaw_deg") c_head = static_cast<int>(i);
        }
        if (c_img < 0 || c_lat < 0 || c_lon < 0)
          throw core::InputError(path + ":" + std::to_string(line_no) +
                                 ": the header must name an image column (file/image), latitude and longitude; it has: " + t.substr(0, 200));
        continue;
      }
    }
    const int need = std::max({c_img, c_lat, c_lon, c_alt}) + 1;
    if (static_cast<int>(f.size()) < need)
      throw core::InputError(path + ":" + std::to_string(line_no) + ": " + std::to_string(f.size()) + " fields where " +
                             std::to_string(need) + " are needed (image,lat,lon[,heading])");
    GeoImage g;
    g.name = f[static_cast<size_t>(c_img)];
    g.path = fs::path(g.name).is_absolute() ? g.name : (base / g.name).string();
    const auto lat = core::parseDouble(f[static_cast<size_t>(c_lat)]), lon = core::parseDouble(f[static_cast<size_t>(c_lon)]);
    if (!lat || !lon || !std::isfinite(*lat) || !std::isfinite(*lon) || std::abs(*lat) > 90 || std::abs(*lon) > 180 ||
        (*lat == 0 && *lon == 0))
      throw core::InputError(path + ":" + std::to_string(line_no) + ": latitude/longitude '" + f[static_cast<size_t>(c_lat)] + "', '" +
                             f[static_cast<size_t>(c_lon)] + "' is not a position");
    g.latitude_deg = *lat;
    g.longitude_deg = *lon;
    if (c_alt >= 0) {
      const auto a = core::parseDouble(f[static_cast<size_t>(c_alt)]);
      if (!a || !std::isfinite(*a))
        throw core::InputError(path + ":" + std::to_string(line_no) + ": altitude '" + f[static_cast<size_t>(c_alt)] + "' is not a number");
      g.altitude_m = *a;
      g.has_altitude = true;
    }
    if (c_head >= 0 && c_head < static_cast<int>(f.size()) && !f[static_cast<size_t>(c_head)].empty()) {
      const auto h = core::parseDouble(f[static_cast<size_t>(c_head)]);
      if (!h || !std::isfinite(*h))
        throw core::InputError(path + ":" + std::to_string(line_no) + ": heading '" + f[static_cast<size_t>(c_head)] + "' is not a number");
      g.heading_deg = std::fmod(std::fmod(*h, 360) + 360, 360);
    }
    out.push_back(g);
  }
  return out;
}

}  // namespace

std::vector<GeoImage> listGeoImages(const std::string& source, std::vector<std::string>* skipped) {
  std::error_code ec;
  if (fs::is_regular_file(source, ec)) {
    if (core::toLower(fs::path(source).extension().string()) != ".csv")
      throw core::InputError(source + ": an appearance map is built from a folder of geo-tagged photos or a CSV of image,lat,lon[,heading]");
    return readCsv(source);
  }
  if (!fs::is_directory(source, ec)) throw core::InputError(source + ": no such folder or CSV file");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(source))
    if (e.is_regular_file() && isImageName(e.path())) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::vector<GeoImage> out;
  for (const auto& p : files) {
    const io::ExifInfo x = io::readExif(p.string());
    if (!x.hasGps()) {
      if (skipped) skipped->push_back(p.filename().string());
      continue;
    }
    GeoImage g;
    g.path = p.string();
    g.name = p.filename().string();
    g.latitude_deg = *x.latitude_deg;
    g.longitude_deg = *x.longitude_deg;
    if (x.altitude_m) {
      g.altitude_m = *x.altitude_m;
      g.has_altitude = true;
    }
    out.push_back(g);
  }
  return out;
}

AppearanceMap AppearanceMap::empty(const DescriptorSpec& spec, const Projection& projection, int dims, double lat0, double lon0,
                                   double alt0) {
  AppearanceMap m;
  m.spec_ = spec;
  m.projection_ = projection;
  m.D_.resize(dims, 0);
  m.lat0_ = lat0;
  m.lon0_ = lon0;
  m.alt0_ = alt0;
  return m;
}

void AppearanceMap::append(const AppearanceEntry& e, const Eigen::VectorXf& d) {
  if (d.size() != D_.rows()) throw core::Error("appearance map: descriptor of " + std::to_string(d.size()) + " dims in a map of " + std::to_string(D_.rows()));
  entries_.push_back(e);
  D_.conservativeResize(Eigen::NoChange, D_.cols() + 1);
  D_.col(D_.cols() - 1) = d;
}

AppearanceMap AppearanceMap::build(const std::vector<GeoImage>& images, const BuildOptions& o) {
  if (images.empty()) throw core::InputError("appearance map: no geo-tagged image to build it from");
  if (const std::string p = o.descriptor.problem(); !p.empty()) throw core::ConfigError("[appearance] " + p);
  const DescriptorSpec spec = resolveDescriptor(o.descriptor);
  const bool colour = spec.type == "onnx" && spec.onnx_input != "grey";
  Eigen::MatrixXf raw(spec.dims(), static_cast<Eigen::Index>(images.size()));
  for (size_t i = 0; i < images.size(); ++i) {
    cv::Mat img;
    try {
      img = cv::imread(images[i].path, colour ? cv::IMREAD_COLOR : cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception& e) {
      throw core::InputError(images[i].path + ": cannot decode the image (" + std::string(e.what()).substr(0, 120) + ")");
    }
    if (img.empty()) throw core::InputError(images[i].path + ": missing or not an image");
    raw.col(static_cast<Eigen::Index>(i)) = describeImage(img, spec);
    if (o.progress && !o.progress(i + 1, images.size())) throw core::Interrupted("appearance map build interrupted");
  }
  bool any_alt = false;
  for (const auto& g : images) any_alt |= g.has_altitude;
  const double alt0 = any_alt ? images.front().altitude_m : 0.0;
  const io::LocalEnuFrame frame(images.front().latitude_deg, images.front().longitude_deg, alt0);
  const Projection P = learnProjection(raw, o.pca_dims);
  AppearanceMap m = empty(spec, P, P.outputDims(static_cast<int>(raw.rows())), images.front().latitude_deg,
                          images.front().longitude_deg, alt0);
  m.D_.resize(m.D_.rows(), static_cast<Eigen::Index>(images.size()));
  m.entries_.reserve(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    AppearanceEntry e;
    e.image = images[i].name;
    e.latitude_deg = images[i].latitude_deg;
    e.longitude_deg = images[i].longitude_deg;
    e.altitude_m = images[i].has_altitude ? images[i].altitude_m : alt0;
    e.enu = frame.toEnu(e.latitude_deg, e.longitude_deg, e.altitude_m);
    e.heading_deg = images[i].heading_deg;
    m.entries_.push_back(e);
    m.D_.col(static_cast<Eigen::Index>(i)) = P.apply(raw.col(static_cast<Eigen::Index>(i)));
  }
  return m;
}

void AppearanceMap::write(const std::string& path) const {
  core::BinaryWriter p;
  p.f64(lat0_);
  p.f64(lon0_);
  p.f64(alt0_);
  p.str(spec_.type);
  p.i32(spec_.width_px);
  p.i32(spec_.height_px);
  p.i32(spec_.cell_px);
  p.i32(spec_.bins);
  // Version 2 adds the onnx descriptor's fields; a hog map stays version 1 (older Orbis reads it).
  const bool onnx = spec_.type == "onnx";
  if (onnx) {
    p.str(spec_.onnx_file);
    p.str(spec_.onnx_fingerprint);
    p.str(spec_.onnx_input);
    p.f64(spec_.onnx_scale);
    p.f64(spec_.onnx_mean);
    p.i32(spec_.onnx_dims);
  }
  const int raw = spec_.dims();
  const int k = projection_.identity() ? 0 : static_cast<int>(projection_.basis.cols());
  p.i32(k);
  if (k > 0) {
    p.raw(projection_.mean.data(), sizeof(float) * static_cast<size_t>(raw));
    p.raw(projection_.basis.data(), sizeof(float) * static_cast<size_t>(raw) * static_cast<size_t>(k));
  }
  p.u64(entries_.size());
  for (const auto& e : entries_) {
    p.str(e.image);
    p.f64(e.latitude_deg);
    p.f64(e.longitude_deg);
    p.f64(e.altitude_m);
    p.vec3(e.enu);
    p.f64(e.heading_deg);
  }
  p.i32(dims());
  p.raw(D_.data(), sizeof(float) * static_cast<size_t>(D_.size()));
  const std::string header = core::checksummedHeader(kMagic, onnx ? kAppearanceMapVersion : 1, 0, p.bytes());
  core::writeFileAtomically(path, {&header, &p.bytes()}, "the appearance map");
}

std::vector<Eigen::VectorXf> AppearanceMap::describeTurned(const cv::Mat& image, int rotations) const {
  std::vector<Eigen::VectorXf> out{describe(image)};
  cv::Mat turned;
  if (rotations == 2) {
    cv::rotate(image, turned, cv::ROTATE_180);
    out.push_back(describe(turned));
  } else if (rotations == 4) {
    for (int code : {cv::ROTATE_90_CLOCKWISE, cv::ROTATE_180, cv::ROTATE_90_COUNTERCLOCKWISE}) {
      cv::rotate(image, turned, code);
      out.push_back(describe(turned));
    }
  }
  return out;
}

bool isAppearanceMapFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char m[8] = {};
  return in.read(m, 8) && std::memcmp(m, kMagic, 8) == 0;
}

AppearanceMap AppearanceMap::read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw core::InputError(path + ": cannot open the appearance map");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.size() < 8 || std::memcmp(bytes.data(), kMagic, 8) != 0)
    throw core::InputError(path + ": not an Orbis appearance map (it does not start with ORBISAPP; build one with orbis appearance build)");
  core::BinaryReader h(bytes.data(), std::min(bytes.size(), kHeaderBytes), path + " (header)");
  char magic[8];
  h.raw(magic, 8, "magic");
  const uint32_t version = h.u32("format version");
  if (version == 0 || version > kAppearanceMapVersion)
    throw core::InputError(path + ": appearance map format version " + std::to_string(version) + "; this Orbis reads version " +
                           std::to_string(kAppearanceMapVersion));
  h.u32("flags");
  const uint64_t size = h.u64("payload size");
  const uint64_t sum = h.u64("checksum");
  if (bytes.size() - kHeaderBytes != size)
    throw core::InputError(path + ": truncated or padded appearance map: the header announces " + std::to_string(size) +
                           " bytes of data, the file holds " + std::to_string(bytes.size() - kHeaderBytes));
  if (core::fnv1a64(bytes.data() + kHeaderBytes, size) != sum) throw core::InputError(path + ": corrupt appearance map (checksum mismatch)");
  core::BinaryReader r(bytes.data() + kHeaderBytes, size, path, kHeaderBytes);
  AppearanceMap m;
  m.file_bytes_ = bytes.size();
  m.lat0_ = r.f64("origin latitude");
  m.lon0_ = r.f64("origin longitude");
  m.alt0_ = r.f64("origin altitude");
  if (!std::isfinite(m.lat0_) || !std::isfinite(m.lon0_) || std::abs(m.lat0_) > 90 || std::abs(m.lon0_) > 180 || !std::isfinite(m.alt0_))
    r.fail("origin is not a geodetic position");
  m.spec_.type = r.str("descriptor type");
  m.spec_.width_px = r.i32("descriptor width");
  m.spec_.height_px = r.i32("descriptor height");
  m.spec_.cell_px = r.i32("descriptor cell");
  m.spec_.bins = r.i32("descriptor bins");
  if (m.spec_.type == "onnx") {
    if (version < 2) r.fail("an onnx descriptor in a version-1 map");
    m.spec_.onnx_file = r.str("onnx model file");
    m.spec_.onnx_fingerprint = r.str("onnx model fingerprint");
    m.spec_.onnx_input = r.str("onnx input");
    m.spec_.onnx_scale = r.f64("onnx scale");
    m.spec_.onnx_mean = r.f64("onnx mean");
    m.spec_.onnx_dims = r.i32("onnx output length");
    if (m.spec_.onnx_fingerprint.empty() || m.spec_.onnx_dims <= 0 || m.spec_.onnx_dims > (1 << 20))
      r.fail("onnx descriptor without a model fingerprint or with " + std::to_string(m.spec_.onnx_dims) + " dims");
  }
  if (const std::string p = m.spec_.problem(); !p.empty()) r.fail(p);
  const int raw = m.spec_.dims();
  const int k = r.i32("projection dims");
  if (k < 0 || k > raw) r.fail("projection of " + std::to_string(k) + " dims from " + std::to_string(raw));
  if (k > 0) {
    if (r.remaining() / sizeof(float) / static_cast<size_t>(raw) < static_cast<size_t>(k) + 1) r.fail("projection larger than the file");
    m.projection_.mean.resize(raw);
    m.projection_.basis.resize(raw, k);
    r.raw(m.projection_.mean.data(), sizeof(float) * static_cast<size_t>(raw), "projection mean");
    r.raw(m.projection_.basis.data(), sizeof(float) * static_cast<size_t>(raw) * static_cast<size_t>(k), "projection basis");
  }
  const size_t n = r.count("entries", 8 + 6 * 8 + 8);
  m.entries_.resize(n);
  for (auto& e : m.entries_) {
    e.image = r.str("entry image");
    e.latitude_deg = r.f64("entry latitude");
    e.longitude_deg = r.f64("entry longitude");
    e.altitude_m = r.f64("entry altitude");
    e.enu = r.vec3("entry position");
    e.heading_deg = r.f64("entry heading");
    if (!e.enu.allFinite() || !std::isfinite(e.latitude_deg) || !std::isfinite(e.longitude_deg)) r.fail("entry " + e.image + " has no finite position");
  }
  const int dims = r.i32("descriptor dims");
  if (dims != (k > 0 ? k : raw)) r.fail("descriptor dims " + std::to_string(dims) + " do not match the descriptor and projection");
  if (r.remaining() != sizeof(float) * static_cast<size_t>(dims) * n)
    r.fail("the descriptor matrix (" + std::to_string(n) + " x " + std::to_string(dims) + ") does not fill the rest of the file");
  m.D_.resize(dims, static_cast<Eigen::Index>(n));
  r.raw(m.D_.data(), sizeof(float) * static_cast<size_t>(m.D_.size()), "descriptors");
  if (!m.D_.allFinite()) r.fail("descriptors are not finite");
  return m;
}

nlohmann::json AppearanceMap::summary() const {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(0), hi = lo;
  if (!entries_.empty()) lo = hi = entries_.front().enu;
  size_t with_heading = 0;
  for (const auto& e : entries_) {
    lo = lo.cwiseMin(e.enu);
    hi = hi.cwiseMax(e.enu);
    with_heading += std::isfinite(e.heading_deg) ? 1 : 0;
  }
  return {{"kind", "appearance map"},
          {"version", spec_.type == "onnx" ? kAppearanceMapVersion : 1u},
          {"entries", entries_.size()},
          {"entries_with_heading", with_heading},
          {"origin", {{"latitude_deg", lat0_}, {"longitude_deg", lon0_}, {"altitude_m", alt0_}}},
          {"extent_m", {{"east", hi.x() - lo.x()}, {"north", hi.y() - lo.y()}, {"up", hi.z() - lo.z()}}},
          {"descriptor", spec_.text()},
          {"descriptor_dims", dims()},
          {"projection", projection_.identity() ? std::string("none") : "PCA to " + std::to_string(projection_.basis.cols()) + " dims"},
          {"file_bytes", file_bytes_},
          {"descriptor_bytes", sizeof(float) * static_cast<size_t>(D_.size())}};
}

}  // namespace orbis::appearance
