// The pose graph on synthetic graphs with known optima.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <random>

#include "orbis/backend/G2o.h"
#include "orbis/backend/PoseGraph.h"

using namespace orbis::backend;
using orbis::core::Sim3;

namespace {

Eigen::Matrix3d yaw(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }

/** A square loop of `n` poses (camera frames: y down, the car turns about y), side 40 m. */
std::vector<Sim3> squareLoop(int n) {
  std::vector<Sim3> truth;
  for (int k = 0; k < n; ++k) {
    const double s = 160.0 * k / n;  // arc length
    const int side = static_cast<int>(s / 40);
    const double along = s - 40 * side;
    Eigen::Vector3d corners[4] = {{0, 0, 0}, {40, 0, 0}, {40, 0, 40}, {0, 0, 40}};
    Eigen::Vector3d dirs[4] = {{1, 0, 0}, {0, 0, 1}, {-1, 0, 0}, {0, 0, -1}};
    const Eigen::Vector3d p = corners[side % 4] + along * dirs[side % 4];
    truth.push_back(Sim3(1, yaw(M_PI / 2 - side * M_PI / 2), p));
  }
  return truth;
}

/** A chain of odometry poses: the first fixed, each linked to the next by its relative pose
 * (rotation sigma 0.01 rad, translation 0.05). */
PoseGraph odometryChain(const std::vector<Sim3>& est) {
  PoseGraph g;
  for (size_t k = 0; k < est.size(); ++k) g.addVertex(static_cast<long>(k), est[k], k == 0);
  for (size_t k = 1; k < est.size(); ++k) {
    Edge e;
    e.from = static_cast<long>(k - 1);
    e.to = static_cast<long>(k);
    e.T_from_to = est[k - 1].inverse() * est[k];
    e.sigma_rot_rad = 0.01;
    e.sigma_trans = 0.05;
    g.addEdge(e);
  }
  return g;
}

/** Odometry with a small systematic yaw error (drift), and the loop from the last pose to the
 * first measured exactly. */
PoseGraph driftedLoop(const std::vector<Sim3>& truth, double yaw_bias, bool add_loop, std::vector<Sim3>* odometry_poses = nullptr) {
  std::vector<Sim3> est{truth[0]};
  for (size_t k = 1; k < truth.size(); ++k) {
    const Sim3 rel = truth[k - 1].inverse() * truth[k];
    const Sim3 noisy(1, rel.R * yaw(yaw_bias), rel.t);
    est.push_back(est.back() * noisy);
  }
  PoseGraph g = odometryChain(est);
  if (add_loop) {
    Edge e;
    e.from = 0;
    e.to = static_cast<long>(truth.size() - 1);
    e.T_from_to = truth.front().inverse() * truth.back();
    e.kind = EdgeKind::Loop;
    e.tag = 0;
    e.sigma_rot_rad = 0.002;
    e.sigma_trans = 0.02;
    g.addEdge(e);
  }
  if (odometry_poses) *odometry_poses = est;
  return g;
}

double rmse(const PoseGraph& g, const std::vector<Sim3>& truth) {
  double s = 0;
  for (size_t k = 0; k < truth.size(); ++k) s += (g.pose(static_cast<long>(k)).t - truth[k].t).squaredNorm();
  return std::sqrt(s / truth.size());
}

}  // namespace

TEST(PoseGraph, ALoopRemovesTheDriftOfASquare) {
  const auto truth = squareLoop(80);
  PoseGraph g = driftedLoop(truth, 0.003, true);
  const double before = rmse(g, truth);
  GraphOptions o;
  o.check_loop_tag = 0;  // the true loop passes the consistency test
  const GraphResult r = g.optimise(o);
  ASSERT_TRUE(r.solved) << r.message;
  const double after = rmse(g, truth);
  EXPECT_GT(before, 2.0);  // ~0.2 deg per pose over 80 poses
  EXPECT_LT(after, 0.25 * before);
  EXPECT_LT((g.pose(79).t - truth[79].t).norm(), 0.3);
  EXPECT_TRUE(r.rejected_loops.empty());
  EXPECT_LT(r.final_cost, r.initial_cost);
}

TEST(PoseGraph, WithoutConstraintsTheOdometryIsTheOptimum) {
  const auto truth = squareLoop(40);
  std::vector<Sim3> odo;
  PoseGraph g = driftedLoop(truth, 0.003, false, &odo);
  ASSERT_TRUE(g.optimise(GraphOptions()).solved);
  for (size_t k = 0; k < odo.size(); ++k) EXPECT_LT((g.pose(static_cast<long>(k)).t - odo[k].t).norm(), 1e-6);
}

TEST(PoseGraph, AWrongLoopIsRejectedAndTheRightOneKept) {
  const auto truth = squareLoop(80);
  PoseGraph g = driftedLoop(truth, 0.003, true);
  // A false loop: pose 60 claimed to be 1 m from pose 20 (they are ~57 m apart).
  Edge bad;
  bad.from = 20;
  bad.to = 60;
  bad.T_from_to = Sim3(1, Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 0, 0));
  bad.kind = EdgeKind::Loop;
  bad.tag = 7;
  bad.sigma_rot_rad = 0.002;
  bad.sigma_trans = 0.02;
  g.addEdge(bad);
  GraphOptions o;
  o.check_loop_tag = 7;
  const GraphResult r = g.optimise(o);
  ASSERT_TRUE(r.solved);
  ASSERT_EQ(r.rejected_loops.size(), 1u);
  EXPECT_EQ(r.rejected_loops[0], 7);
  EXPECT_LT((g.pose(79).t - truth[79].t).norm(), 0.3);
  for (const auto& e : g.edges()) EXPECT_NE(e.tag, 7);
}

TEST(PoseGraph, GpsPriorsPullADriftedTrajectoryAndEstimateTheAlignment) {
  const auto truth = squareLoop(80);
  PoseGraph g = driftedLoop(truth, 0.003, false);
  // ENU = A_true(world); fixes with 1 m noise; the alignment starts 3 degrees and 2 m off.
  const Sim3 A_true(1, Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix(), Eigen::Vector3d(500, 200, 10));
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0, 1.0);
  const Eigen::Vector3d lever(0, -1, 0);
  for (size_t k = 0; k < truth.size(); k += 2) {
    GpsPrior p;
    p.vertex = static_cast<long>(k);
    p.lever_m = lever;
    p.enu = A_true.apply(truth[k].t) + A_true.R * truth[k].R * lever + Eigen::Vector3d(n(rng), n(rng), 0);
    p.sigma_m = Eigen::Vector3d(1, 1, 2);
    g.addGps(p);
  }
  g.setAlignment(Sim3(1, A_true.R * yaw(0.05), A_true.t + Eigen::Vector3d(2, 0, 0)));
  const double before = rmse(g, truth);
  const GraphResult r = g.optimise(GraphOptions());
  ASSERT_TRUE(r.solved);
  EXPECT_LT(rmse(g, truth), 0.5 * before);
  EXPECT_LT(rmse(g, truth), 1.0);
  EXPECT_EQ(r.gps_priors, 40u);
  // The residuals are the fixes' noise (1 m per horizontal axis: sqrt(2) m), less what 80 poses absorb.
  EXPECT_GT(r.gps_horizontal_rmse_m, 1.0);
  EXPECT_LT(r.gps_horizontal_rmse_m, 1.6);
  const Sim3 A = *g.alignment();
  EXPECT_LT(Eigen::AngleAxisd(A.R * A_true.R.transpose()).angle(), 0.02);
}

TEST(PoseGraph, Sim3GraphCorrectsScaleDriftThroughALoop) {
  // Monocular-like odometry: each step's translation is 0.5% shorter than the last.
  const auto truth = squareLoop(80);
  std::vector<Sim3> est{truth[0]};
  double s = 1;
  for (size_t k = 1; k < truth.size(); ++k) {
    Sim3 rel = truth[k - 1].inverse() * truth[k];
    s *= 0.995;
    rel.t *= s;
    est.push_back(est.back() * rel);
  }
  PoseGraph g = odometryChain(est);
  Edge loop;
  loop.from = 0;
  loop.to = 79;
  // The loop as a monocular Sim3 match sees it: the query's camera coordinates (shrunk by s) into
  // the first keyframe's (true metres): scale 1 / s.
  loop.T_from_to = truth[0].inverse() * truth[79];
  loop.T_from_to.scale = 1 / s;
  loop.kind = EdgeKind::Loop;
  loop.sigma_rot_rad = 0.002;
  loop.sigma_trans = 0.02;
  g.addEdge(loop);
  const double before = rmse(g, truth);
  GraphOptions o;
  o.sim3 = true;
  ASSERT_TRUE(g.optimise(o).solved);
  EXPECT_LT(rmse(g, truth), 0.5 * before);
  EXPECT_NEAR(g.pose(79).scale, 1 / s, 0.1 / s);
}

TEST(PoseGraph, RefusesEdgesToUnknownVertices) {
  PoseGraph g;
  g.addVertex(0, Sim3());
  Edge e;
  e.from = 0;
  e.to = 3;
  EXPECT_THROW(g.addEdge(e), std::exception);
  GpsPrior p;
  p.vertex = 0;
  p.enu = Eigen::Vector3d(std::nan(""), 0, 0);
  EXPECT_THROW(g.addGps(p), std::exception);
}

TEST(PoseGraph, G2oFileHasEveryVertexAndEdge) {
  const auto truth = squareLoop(20);
  PoseGraph g = driftedLoop(truth, 0.0, true);
  const std::string path = ::testing::TempDir() + "/orbis_graph.g2o";
  const auto ids = writeG2o(g, path);
  ASSERT_EQ(ids.size(), 20u);
  std::ifstream in(path);
  std::string line;
  int vertices = 0, edges = 0, fixes = 0;
  while (std::getline(in, line)) {
    if (line.rfind("VERTEX_SE3:QUAT ", 0) == 0) ++vertices;
    if (line.rfind("EDGE_SE3:QUAT ", 0) == 0) {
      ++edges;
      std::istringstream is(line.substr(14));
      double v;
      int count = 0;
      while (is >> v) ++count;
      EXPECT_EQ(count, 2 + 7 + 21);
    }
    if (line.rfind("FIX ", 0) == 0) ++fixes;
  }
  EXPECT_EQ(vertices, 20);
  EXPECT_EQ(edges, 20);
  EXPECT_EQ(fixes, 1);
  std::remove(path.c_str());
}
