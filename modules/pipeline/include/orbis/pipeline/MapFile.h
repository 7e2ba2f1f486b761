/** \file MapFile.h
 * The .orbismap map file (`orbis run --save-map`, `orbis localize -m`, `orbis inspect`): every
 * map of a run's Atlas (keyframes, map points, descriptors, bags of words, the keyframe
 * database, covisibility and spanning tree; map/MapSerial.h), each map's SLAM-to-ENU alignment
 * with the ENU origin, the vocabulary's identity, the camera, and the dense maps (per-keyframe
 * stereo clouds and LiDAR scans; mapping/MapBuilder.h).
 *
 * Layout (little-endian):
 *   "ORBISMAP" | u32 format version | u32 section count | u64 payload bytes | u64 FNV-1a 64 of
 *   the payload | payload = sections, each u32 tag (4 ASCII chars) | u64 bytes | bytes.
 * Sections: META (JSON: camera, vocabulary, counts, source log), MAPS, GEO_, DENS (optional).
 * A reader refuses, naming the file: another magic, a newer format version, a payload shorter
 * or longer than the header says (truncated), a checksum that does not match (corrupt), a
 * missing section, or any inconsistency inside a section. Unknown sections are skipped (a later
 * minor addition). Writing goes to a temporary file renamed into place: a failed save leaves no
 * half-written map.
 */
#pragma once

#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>

#include "orbis/features/Vocabulary.h"
#include "orbis/gnss/Alignment.h"
#include "orbis/map/Atlas.h"
#include "orbis/map/Frame.h"
#include "orbis/mapping/MapBuilder.h"

namespace orbis::pipeline {

constexpr uint32_t kMapFileVersion = 1;

/** What a map file is saved from. */
struct MapFileSource {
  const map::Atlas* atlas = nullptr;
  int current_map = -1;
  map::Camera camera;
  bool monocular = false;
  const features::Vocabulary* vocabulary = nullptr;  ///< null: brute-force matching (no bag of words)
  std::string vocabulary_path;
  std::optional<Eigen::Vector3d> enu_origin;          ///< lat_deg, lon_deg, alt_m
  std::map<int, gnss::Alignment> alignments;          ///< per map (only valid ones are used later)
  const mapping::MapBuilder* dense = nullptr;
  std::string rawlog;
};

/** Writes the file; core::Error naming it when it cannot be written. */
void saveMapFile(const std::string& path, const MapFileSource& source);

class MapFile {
 public:
  /** Reads and checks the whole file (header, checksum, sections); core::InputError naming the
   * file on anything it cannot read. The maps are parsed by loadInto(). */
  static MapFile read(const std::string& path);

  const std::string& path() const { return path_; }
  const nlohmann::json& meta() const { return meta_; }
  uint32_t version() const { return version_; }
  const map::Camera& camera() const { return camera_; }
  bool monocular() const { return camera_.monocular(); }
  int firstMapId() const { return first_map_id_; }
  int currentMap() const { return current_map_; }
  uint64_t vocabularyFingerprint() const { return vocabulary_fingerprint_; }
  const std::optional<Eigen::Vector3d>& enuOrigin() const { return origin_; }
  const std::map<int, gnss::Alignment>& alignments() const { return alignments_; }
  bool hasDenseMaps() const { return dense_size_ > 0; }
  size_t fileBytes() const { return file_bytes_; }
  /** Bytes per section tag. */
  const std::map<std::string, size_t>& sectionBytes() const { return section_bytes_; }

  /** Refuses (core::InputError naming the file) a vocabulary other than the one the map was
   * built with (`vocabulary` null: brute-force matching). */
  void checkVocabulary(const features::Vocabulary* vocabulary, const std::string& vocabulary_path) const;
  /** Refuses a camera whose rectified intrinsics differ from the map's (another rig, another
   * resolution, another calibration). */
  void checkCamera(const map::Camera& camera, const std::string& log) const;
  /** Creates the file's maps in `atlas`, which must be new and made with Atlas(firstMapId()). */
  void loadInto(map::Atlas& atlas) const;
  /** The dense maps into a builder (nothing when the file has none). */
  void loadDense(mapping::MapBuilder& builder) const;
  /** What `orbis inspect` prints: the META section, section sizes and per-map counts read from
   * the maps themselves. */
  nlohmann::json describe() const;

 private:
  std::string path_;
  uint32_t version_ = 0;
  nlohmann::json meta_;
  map::Camera camera_;
  int first_map_id_ = 0, current_map_ = -1, map_count_ = 0;
  uint64_t vocabulary_fingerprint_ = 0;
  std::optional<Eigen::Vector3d> origin_;
  std::map<int, gnss::Alignment> alignments_;
  std::string bytes_;  ///< the whole file; sections are read in place
  size_t maps_offset_ = 0, maps_size_ = 0, dense_offset_ = 0, dense_size_ = 0, file_bytes_ = 0;
  std::map<std::string, size_t> section_bytes_;
};

}  // namespace orbis::pipeline
