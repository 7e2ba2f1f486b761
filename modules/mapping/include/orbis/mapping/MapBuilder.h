/** \file MapBuilder.h
 * The maps a user navigates with, built from the keyframe events of the Atlas: a dense stereo
 * cloud per keyframe, kept in the keyframe's own frame (so that loop closures and GPS corrections
 * re-pose it), and at the end of the run the assembled maps in a gravity-aligned map frame (ENU
 * when the map is geo-referenced, else the vehicle frame of the first keyframe): coloured
 * map/cloud.ply, the occupancy grid (map/grid.pgm + grid.yaml, map/grid.gridmap) and
 * map/octomap.bt.
 */
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <condition_variable>
#include <deque>
#include <exception>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "orbis/core/Binary.h"
#include "orbis/core/Params.h"
#include "orbis/map/Events.h"
#include "orbis/map/Map.h"
#include "orbis/mapping/Cloud.h"
#include "orbis/mapping/Grid.h"

namespace orbis::mapping {

struct MappingParams : core::ParamsBase<MappingParams> {
  bool enabled = true;       ///< dense maps from stereo keyframes (a monocular run has none)
  bool save_cloud = true;    ///< map/cloud.ply
  bool stereo_clouds = true; ///< dense stereo clouds of the keyframes; false: the maps are the LiDAR scans alone
  double lidar_min_distance_m = 0.5;   ///< keep a LiDAR scan only once the vehicle moved this far...
  double lidar_min_rotation_deg = 5.0; ///< ...or turned this much since the last kept one (memory grows with the path, not the scan rate)
  bool background = true;    ///< keyframe clouds on a worker thread: the same maps, no frame waits for them
  /** A keyframe gets a dense cloud only once its camera moved this far or turned this much since
   * the last keyframe of its map that got one (0 and 0: every keyframe; RTAB-Map adds a node at
   * 1 Hz by default). The poses are those at insertion, so the choice is the same run to run. */
  double cloud_min_distance_m = 0;
  double cloud_min_rotation_deg = 0;
  std::string section() const override { return "mapping"; }
  std::string description() const override { return "maps from the keyframes: dense cloud, occupancy grid, OctoMap (sections [cloud], [grid], [octomap])"; }
  void describe(core::ParamTable& t) override;
};

struct OctomapParams : core::ParamsBase<OctomapParams> {
  bool enabled = true;
  double resolution_m = 0.2;  ///< 0.1 m costs about 7x the time of 0.2 m (ray casting)
  double max_range_m = 15.0;  ///< rays longer than this are cut (OctoMap's maxrange)
  std::string section() const override { return "octomap"; }
  std::string description() const override { return "3D occupancy (OctoMap, map/octomap.bt)"; }
  void describe(core::ParamTable& t) override;
};

/** Where the maps go: T_map_world takes the SLAM world (the frame of trajectory_tum.txt's
 * rectified keyframe poses) into the gravity-aligned map frame; T_camera_vehicle places the
 * vehicle frame (origin on the ground, z up) in the rectified camera frame, for the ground height
 * under each keyframe. */
struct MapFrame {
  Eigen::Isometry3d T_map_world = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_camera_vehicle = Eigen::Isometry3d::Identity();
  std::string name = "vehicle";  ///< "enu" or "vehicle" (the first keyframe's vehicle frame)
  std::string level = "vehicle"; ///< where "up" came from: "imu" (gravity over the run) or "vehicle"
  double level_tilt_deg = 0;     ///< "imu": the angle between its up and the first vehicle's z
};

/** The map frame for a map: ENU through `enu_from_world` when given, else the vehicle frame of the
 * map's first keyframe (`T_vehicle_camera`: the rectified camera on the vehicle). Level: z along
 * `up_world` (the IMU's gravity in the SLAM world) when given, else along the first vehicle's z
 * (a vehicle standing level at the start); x along the first vehicle's forward. */
MapFrame mapFrame(const map::Map& m, const Eigen::Isometry3d& T_vehicle_camera, const std::optional<Eigen::Isometry3d>& enu_from_world,
                  const std::optional<Eigen::Vector3d>& up_world = std::nullopt);

class MapBuilder {
 public:
  MapBuilder(const MappingParams& mapping, const CloudParams& cloud, const GridParams& grid, const OctomapParams& octomap,
             const map::Camera& camera);
  ~MapBuilder();
  MapBuilder(const MapBuilder&) = delete;
  MapBuilder& operator=(const MapBuilder&) = delete;
  /** Atlas subscriber: computes the dense cloud of each new stereo keyframe, on the worker
   * thread with [mapping] background (each keyframe's cloud depends on its own images only, so
   * the maps are the same either way; a few keyframes wait in a queue, then the caller does). */
  void onEvent(const map::Event& e);
  /** Waits until every queued keyframe cloud is made; rethrows the worker's error. Every reader
   * below waits itself. */
  void finish() const;
  bool background() const { return mapping_.background; }
  /** Assembles map `m` (read after the run: no lock needed then) in `frame` and writes the files
   * under `dir` (created). Returns the summary's "maps" object. */
  nlohmann::json write(const map::Map& m, const MapFrame& frame, const std::string& dir) const;
  /** One set of maps from several builders (the agents of a multi-agent run), each with the map
   * whose keyframes place its clouds and with its own vehicle poses for its scans, all in one SLAM
   * world (the merged frame): the clouds and scans are placed in `frame`, then assembled, filtered
   * and written as write() does, with the parameters of the first builder. The "maps" object
   * sums the parts' counters and lists each part's keyframes and scans. */
  struct Part {
    const MapBuilder* builder = nullptr;
    const map::Map* map = nullptr;
    std::string name;
  };
  static nlohmann::json writeMerged(const std::vector<Part>& parts, const MapFrame& frame, const std::string& dir);
  size_t keyframeClouds() const;
  /** Milliseconds spent on keyframe clouds so far (the pipeline keeps it out of tracking time). */
  double msTotal() const;
  /** A LiDAR scan (points in the sensor frame; `T_vehicle_sensor` its extrinsic) taken at
   * `time_s`: kept voxelised in its own frame and placed after the run through the visual pose
   * of the vehicle at that time (the collaborative-SLAM paper's p' = T_CL^-1 T T_CL p: the
   * camera's corrected pose carried to the LiDAR by the extrinsics). With setVehiclePoses() set,
   * a scan is kept only where the vehicle has a pose and has moved lidar_min_distance_m or turned
   * lidar_min_rotation_deg since the last kept scan (a vehicle standing still adds nothing). */
  void addScan(double time_s, const Eigen::Isometry3d& T_vehicle_sensor, const std::vector<Eigen::Vector3f>& points_sensor);
  size_t scans() const;
  /** Scans dropped: without a vehicle pose at their time, or too close to the last kept one. */
  size_t scansSkipped() const;
  /** Up (against gravity) in the SLAM world of map `m`: at each keyframe the accelerometer's mean
   * specific force (the IMU samples of its frame) carried into the world by the keyframe's final
   * pose, minus the vehicle's acceleration from the keyframe positions (central differences over
   * at least 0.5 s), averaged over the run; nullopt with fewer than 10 such keyframes. */
  std::optional<Eigen::Vector3d> upInWorld(const map::Map& m, const Eigen::Isometry3d& T_vehicle_camera) const;
  /** The vehicle's pose in the SLAM world at a time (null when it is not known there, e.g. a lost
   * stretch): how scans are placed. */
  using VehiclePoseAt = std::function<std::optional<Eigen::Isometry3d>(double time_s)>;
  void setVehiclePoses(VehiclePoseAt f) { vehicle_at_ = std::move(f); }

  /** The assembled cloud in the map frame with its ground labels, the grid (for tests and the
   * bench). */
  struct Assembled {
    PointCloud cloud;
    std::vector<bool> ground;
    OccupancyGrid grid;
    size_t points_before_voxel = 0, keyframes = 0;
    size_t ground_points = 0, obstacle_points = 0;
    size_t scans = 0;  ///< LiDAR scans placed
  };
  Assembled assemble(const map::Map& m, const MapFrame& frame) const;

  /** The dense maps for a map file: every keyframe cloud (in its keyframe's frame, with normals),
   * the keyframes' specific forces and the LiDAR scans (in their sensor frames), so a loaded map
   * can be re-assembled after later corrections. load() replaces what the builder holds and
   * throws core::InputError on a corrupt section. */
  void save(core::BinaryWriter& w) const;
  void load(core::BinaryReader& r);

 private:
  struct KeyFrameCloud {
    PointCloud cloud;                      ///< rectified camera frame of the keyframe
    std::vector<Eigen::Vector3f> normals;  ///< same frame, towards the camera
  };
  /** A keyframe's cloud in the map frame with its labels, and its camera centre. */
  struct Placed {
    Eigen::Vector3d sensor;
    std::vector<Eigen::Vector3f> xyz;
    std::vector<bool> ground, obstacle;
    const KeyFrameCloud* source = nullptr;
  };
  std::vector<Placed> place(const map::Map& m, const MapFrame& frame) const;
  /** The cloud of one keyframe's images (any thread), stored under mutex_. */
  void makeCloud(int map, long keyframe, const cv::Mat& left, const cv::Mat& right, double disparity_offset_px);
  struct CloudJob {
    int map = 0;
    long keyframe = -1;
    cv::Mat left, right;
    double disparity_offset_px = 0;
  };
  void workerLoop();
  // The worker (background): its own lock, never held while a cloud is made.
  mutable std::mutex queue_mutex_;
  mutable std::condition_variable queue_cv_;
  std::deque<CloudJob> jobs_;
  size_t busy_ = 0;        ///< jobs taken, not yet stored
  bool stopping_ = false;
  mutable std::exception_ptr worker_error_;
  std::thread worker_;
  Assembled assemble(const std::vector<Placed>& placed) const;  ///< reads the parameters and the placed clouds (no map is built any more)
  struct Scan {
    double time_s = 0;
    Eigen::Isometry3d T_vehicle_sensor = Eigen::Isometry3d::Identity();
    PointCloud cloud;  ///< sensor frame
  };
  std::vector<Scan> scans_;
  std::optional<Eigen::Isometry3d> last_kept_scan_vehicle_;
  size_t scans_received_ = 0, scans_unposed_ = 0, scans_too_close_ = 0;
  size_t clouds_too_close_ = 0;                     ///< keyframes left without a cloud by the spacing rule
  std::map<int, Eigen::Isometry3d> last_cloud_T_cw_;  ///< per map: the last keyframe that got a cloud (tracker's thread)
  VehiclePoseAt vehicle_at_;
  MappingParams mapping_;
  CloudParams cloud_;
  GridParams grid_;
  OctomapParams octomap_;
  map::Camera camera_;
  mutable std::mutex mutex_;
  std::map<std::pair<int, long>, KeyFrameCloud> clouds_;
  std::map<std::pair<int, long>, Eigen::Vector3d> specific_force_;  ///< mean per keyframe, vehicle frame, m/s^2
  std::vector<double> ms_per_keyframe_;
  size_t raw_points_ = 0, voxel_points_ = 0, filtered_points_ = 0;
};

/** Binary little-endian PLY with x y z (float) and, when coloured, red green blue (uchar). */
void writePly(const std::string& path, const PointCloud& cloud);
/** Reads a PLY as writePly() writes it (binary little-endian vertices with float x y z, optionally
 * uchar red green blue, nothing else); core::InputError naming the file on anything else. */
PointCloud readPly(const std::string& path);

}  // namespace orbis::mapping
