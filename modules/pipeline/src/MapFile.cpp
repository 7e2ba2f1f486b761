#include "orbis/pipeline/MapFile.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"
#include "orbis/map/MapSerial.h"

namespace fs = std::filesystem;

namespace orbis::pipeline {

namespace {

constexpr char kMagic[8] = {'O', 'R', 'B', 'I', 'S', 'M', 'A', 'P'};
constexpr size_t kHeaderBytes = 8 + 4 + 4 + 8 + 8;

void section(core::BinaryWriter& payload, const char tag[5], const std::string& bytes) {
  payload.raw(tag, 4);
  payload.u64(bytes.size());
  payload.raw(bytes.data(), bytes.size());
}

void writeAlignment(core::BinaryWriter& w, const gnss::Alignment& a) {
  w.boolean(a.valid);
  w.str(a.status);
  w.mat3(a.R);
  w.vec3(a.t);
  w.f64(a.scale);
  w.u64(a.pairs);
  w.u64(a.inliers);
  w.f64(a.rmse_m);
  w.f64(a.rmse_horizontal_m);
  w.f64(a.rmse_all_m);
  w.f64(a.spread_m);
  w.f64(a.lateral_m);
}

gnss::Alignment readAlignment(core::BinaryReader& r) {
  gnss::Alignment a;
  a.valid = r.boolean("alignment flag");
  a.status = r.str("alignment status");
  a.R = r.mat3("alignment rotation");
  a.t = r.vec3("alignment translation");
  a.scale = r.f64("alignment scale");
  a.pairs = r.u64("alignment pairs");
  a.inliers = r.u64("alignment inliers");
  a.rmse_m = r.f64("alignment rmse");
  a.rmse_horizontal_m = r.f64("alignment rmse");
  a.rmse_all_m = r.f64("alignment rmse");
  a.spread_m = r.f64("alignment spread");
  a.lateral_m = r.f64("alignment spread");
  if (a.valid && (!a.R.allFinite() || !a.t.allFinite() || !(a.scale > 0))) r.fail("corrupt alignment (not finite)");
  return a;
}

nlohmann::json cameraJson(const map::Camera& c) {
  return {{"fx", c.fx}, {"fy", c.fy}, {"cx", c.cx}, {"cy", c.cy}, {"baseline_m", c.baseline_m}, {"width", c.width}, {"height", c.height}};
}

}  // namespace

void saveMapFile(const std::string& path, const MapFileSource& src) {
  if (!src.atlas) throw core::Error(path + ": no maps to save");
  const std::vector<int> ids = src.atlas->mapIds();
  core::BinaryWriter maps;
  maps.u32(static_cast<uint32_t>(ids.size()));
  nlohmann::json per_map = nlohmann::json::array();
  for (int id : ids) {
    auto m = src.atlas->read(id);
    map::MapSerial::write(maps, *m);
    size_t good_kf = 0;
    for (const auto& [k, kf] : m->keyframes()) good_kf += kf.bad ? 0 : 1;
    per_map.push_back({{"id", id}, {"keyframes", good_kf}, {"keyframes_stored", m->keyframes().size()},
                       {"map_points", m->goodPoints()}, {"map_points_stored", m->points().size()},
                       {"disparity_offset_px", m->disparityOffset()}});
  }
  core::BinaryWriter geo;
  geo.boolean(src.enu_origin.has_value());
  geo.vec3(src.enu_origin.value_or(Eigen::Vector3d::Zero()));
  geo.u64(src.alignments.size());
  for (const auto& [id, a] : src.alignments) {
    geo.i32(id);
    writeAlignment(geo, a);
  }
  core::BinaryWriter dense;
  if (src.dense) src.dense->save(dense);
  const uint64_t fingerprint = src.vocabulary && !src.vocabulary->empty() ? src.vocabulary->fingerprint() : 0;
  nlohmann::json meta = {
      {"format", "orbismap"},
      {"format_version", kMapFileVersion},
      {"mode", src.monocular ? "monocular" : "stereo"},
      {"camera", cameraJson(src.camera)},
      {"vocabulary",
       {{"fingerprint", core::hex64(fingerprint)},
        {"words", src.vocabulary ? src.vocabulary->words() : 0},
        {"file", fingerprint ? fs::path(src.vocabulary_path).filename().string() : std::string("none")}}},
      {"first_map", ids.empty() ? 0 : ids.front()},
      {"current_map", src.current_map},
      {"maps", per_map},
      {"geo_referenced", src.enu_origin.has_value()},
      {"dense_maps", src.dense ? nlohmann::json{{"keyframe_clouds", src.dense->keyframeClouds()}, {"lidar_scans", src.dense->scans()}}
                               : nlohmann::json(false)},
      {"rawlog", src.rawlog}};
  core::BinaryWriter payload;
  section(payload, "META", meta.dump());
  section(payload, "MAPS", maps.bytes());
  section(payload, "GEO_", geo.bytes());
  if (src.dense) section(payload, "DENS", dense.bytes());
  const std::string header = core::checksummedHeader(kMagic, kMapFileVersion, src.dense ? 4 : 3, payload.bytes());
  core::writeFileAtomically(path, {&header, &payload.bytes()}, "the map file");
}

MapFile MapFile::read(const std::string& path) {
  MapFile f;
  f.path_ = path;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw core::InputError(path + ": cannot open the map file");
  f.bytes_.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  const std::string& bytes = f.bytes_;
  f.file_bytes_ = bytes.size();
  if (bytes.size() < 8 || std::memcmp(bytes.data(), kMagic, 8) != 0)
    throw core::InputError(path + ": not an Orbis map file (it does not start with ORBISMAP)");
  core::BinaryReader h(bytes.data(), std::min(bytes.size(), kHeaderBytes), path + " (header)");
  char magic[8];
  h.raw(magic, 8, "magic");
  f.version_ = h.u32("format version");
  if (f.version_ == 0 || f.version_ > kMapFileVersion)
    throw core::InputError(path + ": map file format version " + std::to_string(f.version_) + "; this Orbis reads version " +
                           std::to_string(kMapFileVersion) + (f.version_ > kMapFileVersion ? " (written by a newer Orbis)" : ""));
  const uint32_t sections = h.u32("section count");
  const uint64_t size = h.u64("payload size");
  const uint64_t checksum = h.u64("checksum");
  if (bytes.size() - kHeaderBytes != size)
    throw core::InputError(path + ": truncated or padded map file: the header announces " + std::to_string(size) +
                           " bytes of data, the file holds " + std::to_string(bytes.size() - kHeaderBytes));
  const uint64_t actual = core::fnv1a64(bytes.data() + kHeaderBytes, size);
  if (actual != checksum)
    throw core::InputError(path + ": corrupt map file: checksum " + core::hex64(actual) + " where the header says " +
                           core::hex64(checksum));
  core::BinaryReader payload(bytes.data() + kHeaderBytes, size, path, kHeaderBytes);
  std::string meta_text;
  size_t geo_offset = 0, geo_size = 0;
  bool have_maps = false, have_geo = false;
  for (uint32_t s = 0; s < sections; ++s) {
    char tag[5] = {0};
    payload.raw(tag, 4, "section tag");
    const size_t n = payload.count("section length", 1);
    const size_t at = payload.offset();
    payload.sub(n, path);  // skips the section (bounds checked); read in place below
    f.section_bytes_[tag] = n;
    if (!std::strcmp(tag, "META")) {
      meta_text = bytes.substr(at, n);
    } else if (!std::strcmp(tag, "MAPS")) {
      f.maps_offset_ = at;
      f.maps_size_ = n;
      have_maps = true;
    } else if (!std::strcmp(tag, "GEO_")) {
      geo_offset = at;
      geo_size = n;
      have_geo = true;
    } else if (!std::strcmp(tag, "DENS")) {
      f.dense_offset_ = at;
      f.dense_size_ = n;
    }  // else: an unknown section of a later minor addition, skipped
  }
  if (!payload.atEnd()) payload.fail("data after the last section");
  if (meta_text.empty() || !have_maps || !have_geo)
    throw core::InputError(path + ": map file without its " + std::string(meta_text.empty() ? "META" : !have_maps ? "MAPS" : "GEO_") + " section");
  try {
    f.meta_ = nlohmann::json::parse(meta_text);
    const auto& c = f.meta_.at("camera");
    f.camera_.fx = c.at("fx");
    f.camera_.fy = c.at("fy");
    f.camera_.cx = c.at("cx");
    f.camera_.cy = c.at("cy");
    f.camera_.baseline_m = c.at("baseline_m");
    f.camera_.width = c.at("width");
    f.camera_.height = c.at("height");
    f.first_map_id_ = f.meta_.at("first_map");
    f.current_map_ = f.meta_.at("current_map");
    f.map_count_ = static_cast<int>(f.meta_.at("maps").size());
    f.vocabulary_fingerprint_ = std::stoull(f.meta_.at("vocabulary").at("fingerprint").get<std::string>(), nullptr, 16);
  } catch (const std::exception& e) {
    throw core::InputError(path + ": corrupt META section of the map file: " + e.what());
  }
  core::BinaryReader g(bytes.data() + geo_offset, geo_size, path + " (GEO_ section)", geo_offset);
  const bool has_origin = g.boolean("origin flag");
  const Eigen::Vector3d origin = g.vec3("ENU origin");
  if (has_origin) f.origin_ = origin;
  const size_t n_align = g.count("alignments", 21);
  for (size_t i = 0; i < n_align; ++i) {
    const int id = g.i32("alignment map");
    f.alignments_[id] = readAlignment(g);
  }
  return f;
}

void MapFile::checkVocabulary(const features::Vocabulary* voc, const std::string& voc_path) const {
  const uint64_t fp = voc && !voc->empty() ? voc->fingerprint() : 0;
  if (fp == vocabulary_fingerprint_) return;
  const auto& v = meta_["vocabulary"];
  auto describe = [](uint64_t f, const std::string& file, size_t words) {
    return f == 0 ? std::string("no vocabulary (brute-force matching)")
                  : "vocabulary " + file + " (" + std::to_string(words) + " words, fingerprint " + core::hex64(f) + ")";
  };
  throw core::InputError(path_ + ": the map was built with " +
                         describe(vocabulary_fingerprint_, v.value("file", std::string("?")), v.value("words", size_t{0})) +
                         "; this run uses " + describe(fp, fs::path(voc_path).filename().string(), voc ? voc->words() : 0) +
                         ": bags of words would not match. Set [run] vocabulary_file to the map's vocabulary");
}

void MapFile::checkCamera(const map::Camera& c, const std::string& log) const {
  const map::Camera& m = camera_;
  const bool same = c.width == m.width && c.height == m.height && std::abs(c.fx - m.fx) <= 1e-3 * m.fx &&
                    std::abs(c.fy - m.fy) <= 1e-3 * m.fy && std::abs(c.cx - m.cx) <= 0.5 && std::abs(c.cy - m.cy) <= 0.5 &&
                    std::abs(c.baseline_m - m.baseline_m) <= 1e-3 * std::max(m.baseline_m, 1e-3);
  if (same) return;
  auto text = [](const map::Camera& k) {
    char s[200];
    std::snprintf(s, sizeof s, "%dx%d fx %.2f fy %.2f cx %.2f cy %.2f baseline %.4f m", k.width, k.height, k.fx, k.fy, k.cx, k.cy, k.baseline_m);
    return std::string(s);
  };
  throw core::InputError(path_ + ": the map's camera (" + text(m) + ") is not the camera of " + log + " (" + text(c) +
                         " after rectification): a map only localises the rig it was built with");
}

void MapFile::loadInto(map::Atlas& atlas) const {
  if (!atlas.mapIds().empty() || atlas.nextMapId() != first_map_id_)
    throw core::Error(path_ + ": internal: maps load into a new Atlas made with the file's first map id");
  core::BinaryReader r(bytes_.data() + maps_offset_, maps_size_, path_ + " (MAPS section)", maps_offset_);
  const uint32_t n = r.u32("map count");
  if (static_cast<int>(n) != map_count_) r.fail(std::to_string(n) + " maps where META lists " + std::to_string(map_count_));
  for (uint32_t i = 0; i < n; ++i) {
    const int id = atlas.createMap();
    auto w = atlas.write(id);
    map::MapSerial::read(r, *w);
    // The stereo offset its keyframes carry (files before it have none: 0).
    const auto& entry = meta_.at("maps").at(i);
    if (entry.contains("disparity_offset_px") && entry["disparity_offset_px"].is_number())
      w->setDisparityOffset(entry["disparity_offset_px"].get<double>());
  }
  if (!r.atEnd()) r.fail("data after the last map");
}

void MapFile::loadDense(mapping::MapBuilder& builder) const {
  if (dense_size_ == 0) return;
  core::BinaryReader r(bytes_.data() + dense_offset_, dense_size_, path_ + " (DENS section)", dense_offset_);
  builder.load(r);
  if (!r.atEnd()) r.fail("data after the dense maps");
}

nlohmann::json MapFile::describe() const {
  nlohmann::json j = meta_;
  j["file"] = path_;
  j["file_bytes"] = file_bytes_;
  j["section_bytes"] = section_bytes_;
  // Counts from the maps themselves, not from META.
  map::Atlas atlas(first_map_id_);
  loadInto(atlas);
  nlohmann::json maps = nlohmann::json::array();
  for (int id : atlas.mapIds()) {
    auto m = atlas.read(id);
    size_t good = 0, observations = 0;
    double t0 = 0, t1 = 0, length = 0;
    std::optional<Eigen::Vector3d> last;
    for (const auto& [k, kf] : m->keyframes()) {
      if (kf.bad) continue;
      if (!good) t0 = kf.time_s;
      t1 = kf.time_s;
      ++good;
      if (last) length += (kf.centre() - *last).norm();
      last = kf.centre();
    }
    for (const auto& [p, pt] : m->points())
      if (!pt.bad) observations += pt.observations.size();
    nlohmann::json e = {{"id", id},
                        {"keyframes", good},
                        {"keyframes_culled", m->keyframes().size() - good},
                        {"map_points", m->goodPoints()},
                        {"observations", observations},
                        {"time_span_s", {t0, t1}},
                        {"keyframe_path_length", length},
                        {"scale_fixed", m->scaleFixed()}};
    auto a = alignments_.find(id);
    if (a != alignments_.end())
      e["alignment"] = {{"valid", a->second.valid}, {"status", a->second.status}, {"rmse_m", a->second.rmse_m}, {"pairs", a->second.pairs}};
    maps.push_back(e);
  }
  j["maps"] = maps;
  if (origin_) j["enu_origin"] = {{"latitude_deg", origin_->x()}, {"longitude_deg", origin_->y()}, {"altitude_m", origin_->z()}};
  return j;
}

}  // namespace orbis::pipeline
