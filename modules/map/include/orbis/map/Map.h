/** \file Map.h
 * One map: keyframes, map points, the covisibility graph (shared map points between keyframes),
 * the spanning tree (each keyframe's parent is its strongest covisible when inserted) and the
 * keyframe database. A Map is owned by the Atlas and reached through Atlas::read() / write();
 * other stages refer to keyframes and points by id and never keep pointers across calls.
 *
 * Ids are unique across the maps of an Atlas: the map id sits above bit 32 of every keyframe and
 * point id (mapOf(), localIndex()); map 0's ids are 0, 1, 2, ...
 *
 * Every pose change (local BA, a correction, a whole-map similarity) bumps generation(): work
 * built on an older generation (a local BA solved without the lock) is dropped or re-based.
 * Corrections from outside (Atlas::apply) also bump corrections(), which the tracker watches to
 * re-anchor its last frame on its reference keyframe.
 *
 * Redundant keyframes culled by the local mapper stay in the map marked bad, without features or
 * observations, but with their pose relative to their spanning-tree parent: frames that used
 * them as reference keep a pose that follows later corrections (keyFramePose()).
 */
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <vector>

#include "orbis/core/Sim3.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/map/Correction.h"
#include "orbis/map/Frame.h"
#include "orbis/map/KeyFrameDatabase.h"

namespace orbis::map {

struct Event;
enum class EventKind;

/** Ids: map id above bit 32, the map's own counter below. */
constexpr int kIdMapShift = 32;
constexpr int kMaxMapId = (1 << 20) - 1;
inline long makeId(int map, long local) { return (static_cast<long>(map) << kIdMapShift) | local; }
inline int mapOf(long id) { return static_cast<int>(id >> kIdMapShift); }
inline long localIndex(long id) { return id & ((1L << kIdMapShift) - 1); }

struct MapPoint {
  long id = -1;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< world
  cv::Mat descriptor;                                  ///< the most representative of its observations
  std::map<long, int> observations;                    ///< keyframe id -> keypoint index
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();   ///< mean viewing direction
  double min_distance = 0, max_distance = 0;           ///< scale-invariance range
  long reference_keyframe = -1;
  long first_keyframe = -1;
  int visible = 1, found = 1;  ///< times predicted in view / times matched by the tracker
  bool bad = false;
  double foundRatio() const { return static_cast<double>(found) / visible; }
};

struct KeyFrame {
  long id = -1;
  long frame_id = -1;
  double time_s = 0;
  Eigen::Isometry3d T_cw = Eigen::Isometry3d::Identity();
  features::OrbFeatures features;
  std::vector<double> u_right, depth_m;
  std::vector<bool> close;
  std::vector<long> map_points;
  features::BowVector bow;
  features::FeatureVector fv;
  std::vector<std::vector<int>> grid;
  double grid_cell_w = 1, grid_cell_h = 1;
  std::map<long, int> covisibility;  ///< keyframe id -> shared map points
  long parent = -1;
  bool bad = false;
  Eigen::Isometry3d T_c_parent = Eigen::Isometry3d::Identity();  ///< kept when culled
  /** A position prior from outside (GPS-SLAM): the point `prior_lever` of the camera frame (the
   * antenna) should be at `prior_position` (world), with `prior_sigma` (world units). Local
   * bundle adjustment adds it as a residual. Set through a ConstraintSink (Constraints.h). */
  bool has_position_prior = false;
  Eigen::Vector3d prior_position = Eigen::Vector3d::Zero(), prior_lever = Eigen::Vector3d::Zero();
  double prior_sigma = 1.0;
  /** A gravity prior (IMU): the world's down direction should be `prior_down_camera` in the
   * camera frame, within `prior_gravity_sigma_rad`. Local bundle adjustment holds the keyframe's
   * tilt to it against the map's consensus down direction. */
  bool has_gravity_prior = false;
  Eigen::Vector3d prior_down_camera = Eigen::Vector3d::UnitY();
  double prior_gravity_sigma_rad = 0.05;
  /** The frame's images and sensor data until the keyframe is announced (KeyFrameInserted
   * takes them). */
  cv::Mat image_left, image_right;
  FrameSensors sensors;
  bool announced = false;
  /** Position of keypoint i in the right image, or < 0. */
  bool stereo(int i) const { return u_right[static_cast<size_t>(i)] >= 0; }
  Eigen::Vector3d unprojectWorld(int i, double fx, double fy, double cx, double cy) const;
  Eigen::Vector3d centre() const { return T_cw.inverse().translation(); }
  Frame asFrame() const;
};

class Map {
 public:
  explicit Map(int id = 0) : id_(id) {}
  int id() const { return id_; }

  long addKeyFrame(const Frame& frame);
  long addMapPoint(const Eigen::Vector3d& position, long keyframe, int keypoint);
  void addObservation(long point, long keyframe, int keypoint);
  void eraseObservation(long point, long keyframe);
  void setBad(long point);
  /** Recomputes a point's descriptor, normal and distance range from its observations. */
  void updatePoint(long point, const features::OrbExtractor& orb);
  /** Recomputes the covisibility of a keyframe (and its neighbours' links to it). */
  void updateConnections(long keyframe);
  /** Up to `n` covisible keyframes, strongest first (ties by id). */
  std::vector<long> bestCovisible(long keyframe, size_t n) const;
  /** Sets a keyframe's pose (local BA, initialisation). The caller bumps generation() once for a
   * batch of such changes (bumpGeneration()). */
  void setKeyFramePose(long keyframe, const Eigen::Isometry3d& T_cw) { keyframes_.at(keyframe).T_cw = T_cw; }
  void bumpGeneration() { ++generation_; }
  uint64_t generation() const { return generation_; }
  /** Corrections applied from outside (Atlas::apply); the tracker re-anchors when it changes. */
  int corrections() const { return static_cast<int>(corrections_.size()); }
  /** The world change correction `index` made as seen by `keyframe` (identity when it did not
   * move it): the tracker moves its last frame by the one of its reference keyframe. */
  core::Sim3 worldChange(int index, long keyframe) const;
  /** Product of the camera-frame scale changes of corrections [from, now) at `keyframe`: a frame
   * pose kept relative to that keyframe scales by it. */
  double scaleSince(int from, long keyframe) const;
  /** Applies a correction batch in one pass (Atlas::apply holds the lock). */
  CorrectionResult applyCorrection(const PoseCorrection& c);
  /** The scale of a stereo map is metric: a whole-map similarity with a scale is refused. */
  void setScaleFixed(bool fixed) { scale_fixed_ = fixed; }
  bool scaleFixed() const { return scale_fixed_; }
  /** The disparity offset (px) in every keyframe's u_right and depth_m: taken from the first
   * keyframe's frame, then moved by shiftDisparities (local BA's estimate). addKeyFrame brings a
   * frame with another offset to this one. */
  double disparityOffset() const { return disparity_offset_px_; }
  /** Adds `delta_px` to the disparity of every stereo observation of every keyframe. */
  void shiftDisparities(double delta_px);
  /** Loading a saved map: the offset its keyframes were saved with (nothing is shifted). */
  void setDisparityOffset(double px) { disparity_offset_px_ = px; }
  /** How many local BAs have estimated the offset (its running mean's count). */
  int disparityOffsetEstimates() const { return disparity_offset_estimates_; }
  void countDisparityOffsetEstimate() { ++disparity_offset_estimates_; }
  /** Pose of a keyframe, through its parents when it was culled. */
  Eigen::Isometry3d keyFramePose(long keyframe) const;
  /** Culls a keyframe: drops its observations and links, re-parents its children, keeps its
   * pose relative to its parent, removes it from the database. Posts KeyFrameCulled when the
   * keyframe was announced. */
  void setBadKeyFrame(long keyframe);
  /** Replaces point `old_id` by `new_id` in every keyframe that observes it (fusion). */
  void replacePoint(long old_id, long new_id);
  /** Adds a keyframe (with its bag of words) to the keyframe database. */
  void addToDatabase(long keyframe);
  const KeyFrameDatabase& database() const { return database_; }
  /** Relocalisation candidates for a bag of words (KeyFrameDatabase). */
  std::vector<long> relocalisationCandidates(const features::BowVector& bow) const {
    return database_.relocalisationCandidates(bow, *this);
  }
  /** Posts KeyFrameInserted for a keyframe local mapping has handled (once; it takes the frame's
   * images and sensor data). */
  void announceKeyFrame(long keyframe);
  /** Posts KeyFramesRefined for these keyframes (local BA moved them). */
  void announceRefined(const std::vector<long>& keyframes);
  void postMapStarted();
  /** Where events go (the Atlas sets it; none: events are dropped, as in unit tests of a bare Map). */
  void setEventSink(std::function<void(Event&&)> sink) { sink_ = std::move(sink); }

  KeyFrame& keyframe(long id) { return keyframes_.at(id); }
  const KeyFrame& keyframe(long id) const { return keyframes_.at(id); }
  MapPoint& point(long id) { return points_.at(id); }
  const MapPoint& point(long id) const { return points_.at(id); }
  bool hasKeyFrame(long id) const { return keyframes_.count(id) > 0; }
  bool hasPoint(long id) const { return points_.count(id) > 0; }
  bool pointIsGood(long id) const {
    auto it = points_.find(id);
    return it != points_.end() && !it->second.bad;
  }
  const std::map<long, KeyFrame>& keyframes() const { return keyframes_; }
  const std::map<long, MapPoint>& points() const { return points_; }
  size_t goodPoints() const;
  /** The good points of these keyframes, each once, in the keyframes' order. */
  std::vector<long> pointsOf(const std::vector<long>& keyframes) const;
  /** Median depth (camera z at pose T_cw) of the good ones among `points` (-1 entries skipped),
   * as ORB-SLAM's ComputeSceneMedianDepth; nullopt when there are none. */
  std::optional<double> medianDepth(const Eigen::Isometry3d& T_cw, const std::vector<long>& points) const;
  void erasePoint(long id);
  /** Empties the map (a failed initialisation); its id, generation and corrections go on. */
  void clear();

 private:
  friend struct MapSerial;  // MapSerial.h: the map file's reader and writer
  struct CorrectionRecord {
    bool whole_map = false;
    core::Sim3 similarity;                  ///< whole map
    std::map<long, core::Sim3> per_keyframe;  ///< keyframe batches: each keyframe's world change
  };
  void post(Event&& e) const;
  /** An event of this map, stamped with its generation. */
  Event event(EventKind kind) const;
  int id_;
  std::map<long, KeyFrame> keyframes_;
  std::map<long, MapPoint> points_;
  long next_kf_ = 0, next_point_ = 0;
  KeyFrameDatabase database_;
  uint64_t generation_ = 0;
  std::vector<CorrectionRecord> corrections_;
  bool scale_fixed_ = false;
  double disparity_offset_px_ = 0;
  int disparity_offset_estimates_ = 0;
  std::function<void(Event&&)> sink_;
};

}  // namespace orbis::map
