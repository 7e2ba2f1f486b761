/** \file AppearanceMap.h
 * An appearance map (AGA-SLAM): geo-tagged images of a place, taken at another time (Street
 * View, Mapillary, a previous drive), each kept as one holistic descriptor with its position
 * (and heading when known) in a local ENU frame whose geodetic origin the map stores.
 *
 * `orbis appearance build` makes one from a photo folder (GPS from EXIF), a CSV of
 * image,lat,lon[,alt][,heading] (a header names the columns; the simulator's
 * street_images.csv is one) and writes a versioned `.appmap`: magic "ORBISAPP", version, payload
 * size and FNV-1a checksum, then the origin, the descriptor spec, the PCA projection, the
 * entries and the descriptor matrix. A foreign, truncated or corrupt file is refused naming it.
 */
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "orbis/appearance/Descriptor.h"

namespace orbis::appearance {

/** 2: the onnx descriptor's fields (model, fingerprint, input, scale, mean, output length);
 * maps of the hog descriptor are still written as version 1. */
inline constexpr uint32_t kAppearanceMapVersion = 2;

struct AppearanceEntry {
  std::string image;  ///< as given (relative to the source folder or CSV)
  double latitude_deg = 0, longitude_deg = 0, altitude_m = 0;
  Eigen::Vector3d enu = Eigen::Vector3d::Zero();  ///< in the map's ENU frame
  double heading_deg = std::nan("");             ///< clockwise from north; NaN: unknown
};

/** One geo-tagged image to put in a map. */
struct GeoImage {
  std::string path;   ///< readable path
  std::string name;   ///< as stored
  double latitude_deg = 0, longitude_deg = 0, altitude_m = 0;
  double heading_deg = std::nan("");
  bool has_altitude = false;
};

/** The geo-tagged images of a folder (EXIF GPS; images without a fix are listed in `skipped`)
 * or of a CSV (`.csv`): core::InputError naming file and line for a bad row. */
std::vector<GeoImage> listGeoImages(const std::string& source, std::vector<std::string>* skipped = nullptr);

struct BuildOptions {
  DescriptorSpec descriptor;
  int pca_dims = 128;  ///< 0: raw descriptors
  /** Called after each image (done, total); return false to stop (core::Interrupted). */
  std::function<bool(size_t, size_t)> progress;
};

class AppearanceMap {
 public:
  /** Descriptors of every image; the ENU origin is the first image's position (at altitude 0
   * when no image has one). core::InputError for an unreadable image, or with no image. */
  static AppearanceMap build(const std::vector<GeoImage>& images, const BuildOptions& options);
  static AppearanceMap read(const std::string& path);
  void write(const std::string& path) const;

  size_t size() const { return entries_.size(); }
  const std::vector<AppearanceEntry>& entries() const { return entries_; }
  const DescriptorSpec& descriptor() const { return spec_; }
  const Projection& projection() const { return projection_; }
  /** dims x N, unit columns (projected). */
  const Eigen::MatrixXf& descriptors() const { return D_; }
  int dims() const { return static_cast<int>(D_.rows()); }
  double originLatitudeDeg() const { return lat0_; }
  double originLongitudeDeg() const { return lon0_; }
  double originAltitudeM() const { return alt0_; }
  /** Queries of an onnx map are described by this model file (the run's [appearance] onnx_file);
   * it must be the model the map was built with (same fingerprint; checked when it is loaded). */
  void setOnnxFile(const std::string& path) { spec_.onnx_file = path; }
  /** The query descriptor of an image, as the map's descriptors were made. */
  Eigen::VectorXf describe(const cv::Mat& image) const { return projection_.apply(describeImage(image, spec_)); }
  /** The query descriptors of an image turned by 0, 180 (rotations 2) or 0, 90, 180, 270 degrees
   * (4): nadir photos of a lawnmower survey see the ground turned half round on every other line. */
  std::vector<Eigen::VectorXf> describeTurned(const cv::Mat& image, int rotations) const;
  /** For orbis inspect: entries, extent, descriptor, size, origin. */
  nlohmann::json summary() const;
  /** Adds entries with given descriptors (tests and the bench's large synthetic maps). */
  void append(const AppearanceEntry& e, const Eigen::VectorXf& descriptor);
  static AppearanceMap empty(const DescriptorSpec& spec, const Projection& projection, int dims, double lat0, double lon0, double alt0);

 private:
  DescriptorSpec spec_;
  Projection projection_;
  std::vector<AppearanceEntry> entries_;
  Eigen::MatrixXf D_;
  double lat0_ = 0, lon0_ = 0, alt0_ = 0;
  uint64_t file_bytes_ = 0;
};

/** True when the file starts with the appearance map's magic (orbis inspect). */
bool isAppearanceMapFile(const std::string& path);

}  // namespace orbis::appearance
