/** \file PoseGraph.h
 * A keyframe pose graph on Ceres: SE(3) vertices (or Sim(3) for a monocular map without a metric
 * anchor), relative-pose edges (spanning tree, covisibility, loops), GPS position priors in ENU
 * through the map's SLAM-to-ENU alignment (a variable of the graph), position priors in the world
 * frame, IMU gravity priors on roll and pitch, and any further factor through GraphFactor.
 *
 * Optimisation is bounded in time and iterations. A new loop edge (GraphOptions::check_loop_tag)
 * is tested for consistency: the graph is solved with and without it from the same initial
 * values, and the loop is rejected when it raises the solved cost by more than a chi-square bound
 * (a wrong loop either keeps a large error or bends the odometry to fit; both raise the cost).
 *
 * Vertex poses are camera-to-world similarities S_wc (Factors.h); the graph does not know maps,
 * events or the Atlas (Backend.h wires it to them), so it is tested on synthetic graphs alone.
 */
#pragma once

#include <Eigen/Geometry>

#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "orbis/core/Sim3.h"

namespace ceres {
class Problem;
}

namespace orbis::backend {

enum class EdgeKind { Odometry, Covisibility, Loop, Extra };
std::string toString(EdgeKind kind);

/** The pose of vertex `to` in the frame of vertex `from` (S_from^-1 S_to), with its standard
 * deviations: rotation (rad), translation (the `from` frame's units) and log scale (Sim(3)). */
struct Edge {
  long from = -1, to = -1;
  core::Sim3 T_from_to;
  double sigma_rot_rad = 0.01, sigma_trans = 0.05, sigma_log_scale = 0.01;
  EdgeKind kind = EdgeKind::Odometry;
  int tag = -1;  ///< the caller's number for it (the loop's index), reported when rejected
};

/** A GPS fix at a vertex's time, in ENU metres; `lever_m` is the antenna in the camera frame. */
struct GpsPrior {
  long vertex = -1;
  Eigen::Vector3d enu = Eigen::Vector3d::Zero();
  Eigen::Vector3d lever_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d sigma_m = Eigen::Vector3d::Ones();  ///< east, north, up
};

/** A position in the world frame of the graph (world units). */
struct WorldPrior {
  long vertex = -1;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d lever = Eigen::Vector3d::Zero();
  double sigma = 1;
};

/** Gravity measured at a vertex: its unit direction in the camera frame. */
struct GravityMeasurement {
  long vertex = -1;
  Eigen::Vector3d down_camera = Eigen::Vector3d::UnitY();
  double sigma_rad = 0.02;
};

/** Where a factor finds the graph's parameter blocks (Factors.h layouts). */
class Blocks {
 public:
  virtual ~Blocks() = default;
  virtual bool has(long vertex) const = 0;
  virtual double* rotation(long vertex) = 0;     ///< quaternion x, y, z, w
  virtual double* translation(long vertex) = 0;  ///< camera centre
  virtual double* logScale(long vertex) = 0;
};

/** The open interface for further constraints (appearance-map positions, ...): a factor adds its
 * residual blocks to the problem; it must use only the blocks of vertices that exist. */
class GraphFactor {
 public:
  virtual ~GraphFactor() = default;
  virtual std::string name() const = 0;
  virtual void addTo(ceres::Problem& problem, Blocks& blocks) const = 0;
};

struct GraphOptions {
  bool sim3 = false;            ///< free vertex scales (monocular map without GPS)
  double max_time_s = 0.5;      ///< solver wall-clock bound per solve (0: none, only max_iterations: deterministic)
  int max_iterations = 50;
  double gps_huber_sigmas = 3;  ///< robust loss on GPS priors: quadratic within this many sigmas
  bool estimate_alignment = true;     ///< alignment as a variable (else held at its initial value)
  bool alignment_scale = false;       ///< the alignment's scale free (monocular maps)
  double loop_max_chi2 = 16.81;       ///< rise of the whitened squared error (2 x cost) a new loop may cause (chi2 6 DoF, 99%)
  int check_loop_tag = -1;            ///< the loop edge (by tag) to test; -1: none
  int threads = 1;
};

struct GraphResult {
  bool solved = false;
  std::string message;
  double ms = 0;
  int iterations = 0, solves = 0;
  double initial_cost = 0, final_cost = 0;
  std::vector<int> rejected_loops;  ///< tags of the loop edges rejected
  double loop_chi2_rise = 0;        ///< the tested loop's rise of 2 x cost
  size_t gps_priors = 0;
  double gps_rmse_m = 0, gps_horizontal_rmse_m = 0;  ///< antenna residuals at the solution
};

class PoseGraph {
 public:
  /** `S_wc`: camera-to-world similarity; `fixed`: held constant (the gauge). */
  void addVertex(long id, const core::Sim3& S_wc, bool fixed = false);
  bool hasVertex(long id) const { return vertices_.count(id) > 0; }
  /** core::Error when an end is not a vertex. */
  void addEdge(const Edge& edge);
  void addGps(const GpsPrior& prior);
  void addWorldPrior(const WorldPrior& prior);
  void addGravity(const GravityMeasurement& g);
  void addFactor(std::shared_ptr<const GraphFactor> factor) { factors_.push_back(std::move(factor)); }
  /** The initial SLAM-to-ENU alignment (world -> ENU); needed before GPS priors count. */
  void setAlignment(const core::Sim3& world_to_enu) { alignment_ = world_to_enu; }
  std::optional<core::Sim3> alignment() const { return alignment_; }
  /** The world's gravity direction (unit), estimated with gravity measurements. */
  Eigen::Vector3d gravity() const { return gravity_; }

  GraphResult optimise(const GraphOptions& options);

  const core::Sim3& pose(long id) const;
  const std::map<long, core::Sim3>& poses() const { return vertices_; }
  bool fixed(long id) const { return fixed_.count(id) > 0; }
  const std::vector<Edge>& edges() const { return edges_; }
  const std::vector<GpsPrior>& gps() const { return gps_; }
  /** An edge's whitened squared error at the current poses. */
  double chi2(const Edge& edge) const;
  /** Antenna residual (predicted - measured, metres) of a GPS prior at the current solution. */
  Eigen::Vector3d gpsResidual(const GpsPrior& prior) const;

 private:
  void solveOnce(const GraphOptions& options, const std::vector<bool>& active, GraphResult& result);
  std::map<long, core::Sim3> vertices_;
  std::set<long> fixed_;
  std::vector<Edge> edges_;
  std::vector<GpsPrior> gps_;
  std::vector<WorldPrior> world_;
  std::vector<GravityMeasurement> gravity_measurements_;
  std::vector<std::shared_ptr<const GraphFactor>> factors_;
  std::optional<core::Sim3> alignment_;
  Eigen::Vector3d gravity_ = Eigen::Vector3d::UnitY();
  bool gravity_initialised_ = false;
};

}  // namespace orbis::backend
