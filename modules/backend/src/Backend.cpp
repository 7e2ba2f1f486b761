#include "orbis/backend/Backend.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/core/Stats.h"
#include "orbis/tracking/Matcher.h"
#include "orbis/tracking/Optimizer.h"

namespace orbis::backend {

namespace {
using core::msSince;
constexpr double kDeg = M_PI / 180;
}  // namespace

void BackendParams::describe(core::ParamTable& t) {
  t.add("enabled", enabled, "pose-graph back-end (loop closing, GPS and gravity priors); false: tracking and local mapping only");
  t.add("optimise_every_keyframes", optimise_every_keyframes, "with GPS/gravity priors: also solve and correct the live map every this many keyframes (0: only after loops and at the end; measured: every 10 keyframes doubled the geo error on the simulated city with GPS outages)").min(0);
  t.add("max_time_s", max_time_s, "solver time bound per solve in real-time mode (--threads 2 and more; sequential runs are bounded by max_iterations only, so that they are deterministic)").min(0.001);
  t.add("max_iterations", max_iterations, "solver iterations per solve").min(1);
  t.add("odometry_sigma_rot_deg", odometry_sigma_rot_deg, "spanning-tree edge rotation sigma").min(1e-6, false);
  t.add("odometry_sigma_rot_deg_per_m", odometry_sigma_rot_deg_per_m, "... plus this per metre of edge length").min(0);
  t.add("odometry_sigma_trans_m", odometry_sigma_trans_m, "spanning-tree edge translation sigma").min(1e-6, false);
  t.add("odometry_sigma_trans_ratio", odometry_sigma_trans_ratio, "... plus this share of the edge length").min(0);
  t.add("odometry_sigma_log_scale", odometry_sigma_log_scale, "monocular maps (Sim(3) edges): log-scale sigma").min(1e-6, false);
  t.add("covisibility_edges", covisibility_edges,
        "covisibility edges besides the spanning tree (ORB-SLAM's essential graph); false: spanning tree and loops only, so that "
        "GPS priors can reshape a map whose tracked shape is weak (photo surveys)");
  t.add("covisibility_min_points", covisibility_min_points, "covisibility edges between keyframes sharing at least this many points (ORB-SLAM2: 100); sigmas shrink with sqrt(shared / this)").min(1);
  t.add("loop_sigma_rot_deg", loop_sigma_rot_deg, "loop edge rotation sigma").min(1e-6, false);
  t.add("loop_sigma_trans_m", loop_sigma_trans_m, "loop edge translation sigma").min(1e-6, false);
  t.add("loop_sigma_log_scale", loop_sigma_log_scale, "loop edge log-scale sigma (monocular)").min(1e-6, false);
  t.add("loop_max_chi2", loop_max_chi2, "a new loop is rejected when it raises the solved graph's whitened squared error by more (chi2 6 DoF 99%: 16.81)").min(0.1);
  t.add("global_bundle_adjustment", global_bundle_adjustment, "a global bundle adjustment after each accepted loop (ORB-SLAM's); in real-time runs it is dropped when the map moved meanwhile");
  t.add("global_ba_iterations", global_ba_iterations, "its iterations").min(1);
  t.add("gps_priors", gps_priors, "GPS fixes of the keyframes as position priors in ENU (when the log has GPS)");
  t.add("gps_vertical_sigma_factor", gps_vertical_sigma_factor, "vertical sigma = this x the fix's horizontal sigma").min(0.1);
  t.add("gps_min_sigma_m", gps_min_sigma_m, "floor on a fix's sigma").min(1e-4);
  t.add("gps_huber_sigmas", gps_huber_sigmas, "robust (Huber) loss on GPS priors: quadratic within this many sigmas").min(0.1);
  t.add("gps_min_keyframes", gps_min_keyframes, "keyframes with a fix before the SLAM-to-ENU alignment is estimated").min(3);
  t.add("gps_min_spread_m", gps_min_spread_m, "... and their spread (largest distance from their mean)").min(0);
  t.add("gps_min_lateral_m", gps_min_lateral_m, "... and their spread across the main direction (std. dev.; a straight path leaves the roll free)").min(0);
}

Backend::Backend(const BackendParams& params, const LoopClosingParams& loops, map::Atlas& atlas, const map::Camera& camera,
                 const features::OrbExtractor& orb, bool threaded, bool use_gps, double far_disparity_weight)
    : params_(params), loop_params_(loops), atlas_(atlas), camera_(camera), orb_(orb), far_disparity_weight_(far_disparity_weight),
      use_gps_(use_gps && params.gps_priors),
      threaded_(threaded) {
  if (threaded_) {
    worker_ = std::thread([this] {
      for (;;) {
        map::Event e;
        {
          std::unique_lock<std::mutex> lock(queue_mutex_);
          queue_cv_.wait(lock, [&] { return closing_ || !queue_.empty(); });
          if (queue_.empty()) return;
          e = std::move(queue_.front());
          queue_.pop_front();
        }
        try {
          handle(e);
        } catch (...) {
          std::lock_guard<std::mutex> lock(queue_mutex_);
          worker_error_ = std::current_exception();
          queue_.clear();
          return;
        }
      }
    });
  }
}

Backend::~Backend() {
  if (worker_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      closing_ = true;
    }
    queue_cv_.notify_all();
    worker_.join();
  }
}

void Backend::setAntennaInCamera(const Eigen::Vector3d& lever_m) {
  std::lock_guard<std::mutex> lock(mutex_);
  antenna_camera_ = lever_m;
}

void Backend::onEvent(const map::Event& e) {
  if (e.kind != map::EventKind::KeyFrameInserted && e.kind != map::EventKind::MapStarted) return;
  if (!threaded_) {
    handle(e);
    return;
  }
  map::Event copy = e;
  copy.left.release();
  copy.right.release();
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    if (worker_error_ || closing_) return;
    queue_.push_back(std::move(copy));
  }
  queue_cv_.notify_one();
}

Backend::MapState& Backend::state(int map) { return states_[map]; }

void Backend::handle(const map::Event& e) {
  if (e.kind == map::EventKind::MapStarted) {
    std::lock_guard<std::mutex> lock(mutex_);
    state(e.map);
    return;
  }
  keyFrameInserted(e);
}

GraphOptions Backend::options(bool monocular) const {
  GraphOptions o;
  o.sim3 = monocular;
  o.alignment_scale = monocular;
  // The wall-clock bound only where the back-end runs beside the tracker (real-time mode): in a
  // sequential run it would make the result depend on the machine's load (a loaded machine
  // stops a solve after fewer iterations), and the offline pipeline is deterministic.
  o.max_time_s = threaded_ ? params_.max_time_s : 0;
  o.max_iterations = params_.max_iterations;
  o.gps_huber_sigmas = params_.gps_huber_sigmas;
  o.loop_max_chi2 = params_.loop_max_chi2;
  return o;
}

void Backend::keyFrameInserted(const map::Event& e) {
  if (e.keyframes.empty()) return;
  const long kf = e.keyframes.front().id;
  std::optional<LoopCandidateRecord> loop;
  bool solve = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    MapState& s = state(e.map);
    KeyFrameInfo info;
    info.time_s = e.keyframes.front().time_s;
    if (e.sensors.gps && e.sensors.gps->enu.allFinite()) info.gps = e.sensors.gps;  // (the loop GPS gate uses it too)
    s.keyframes[kf] = info;
    stats_.keyframes++;
    if (loop_params_.enabled) {
      const auto t0 = std::chrono::steady_clock::now();
      auto reader = atlas_.read(e.map);
      const map::Map& m = *reader;
      LoopContext ctx;
      ctx.gps = [&](long id) -> std::optional<Eigen::Vector3d> {
        auto it = s.keyframes.find(id);
        if (it == s.keyframes.end() || !it->second.gps) return std::nullopt;
        return it->second.gps->enu;
      };
      // Path length along the keyframes in creation (id) order, cumulated once per query.
      std::map<long, double> along;
      {
        double len = 0;
        std::optional<Eigen::Vector3d> prev;
        for (const auto& [id, k] : m.keyframes()) {
          const Eigen::Vector3d c = m.keyFramePose(id).inverse().translation();
          if (prev) len += (c - *prev).norm();
          prev = c;
          along[id] = len;
        }
      }
      ctx.path_m = [&](long a, long b) { return std::abs(along.at(b) - along.at(a)); };
      ctx.centre = [&](long id) -> Eigen::Vector3d { return m.keyFramePose(id).inverse().translation(); };
      auto& detector = detectors_[e.map];
      if (!detector) detector = std::make_unique<LoopDetector>(loop_params_, camera_, orb_);
      loop = detector->process(m, kf, ctx, stats_.candidates);
      stats_.ms_loop_detection.push_back(msSince(t0));
    }
    if (loop) {
      map::LoopConstraint c;
      c.from = loop->match;
      c.to = loop->query;
      c.T_from_to = loop->T_match_query;
      c.inliers = loop->inliers;
      s.loops.push_back(c);
      stats_.loops_accepted++;
      core::logInfo("loop closed in map " + std::to_string(e.map) + ": keyframe " + std::to_string(loop->query) + " on keyframe " +
                    std::to_string(loop->match) + " (" + std::to_string(loop->inliers) + " inliers)");
      detectors_.at(e.map)->loopClosed(kf);
      solve = true;
    } else if (s.solve_requested) {
      s.solve_requested = false;
      s.since_solve++;
      solve = true;
    } else {
      s.since_solve++;
      // (the scan for a GPS fix only when a periodic solve is due)
      if (params_.optimise_every_keyframes > 0 && s.since_solve >= params_.optimise_every_keyframes) {
        bool has_gps = false;
        for (const auto& [id, k] : s.keyframes)
          if (use_gps_ && k.gps) {
            has_gps = true;
            break;
          }
        solve = has_gps || !s.gravity.empty() || !s.world_priors.empty() || !s.enu_priors.empty();
      }
    }
  }
  if (solve) optimise(e.map, loop ? "loop" : "priors", kf, loop);
}

namespace {
/** lambda_2: the odometry and loop terms' weight w divides their sigmas by sqrt(w). */
void weightEdge(Edge& e, double w) {
  if (w == 1.0) return;
  const double f = 1.0 / std::sqrt(w);
  e.sigma_rot_rad *= f;
  e.sigma_trans *= f;
  e.sigma_log_scale *= f;
}
}

PoseGraph Backend::buildGraph(const map::Map& m, const MapState& s, std::optional<core::Sim3>* alignment_out) const {
  PoseGraph g;
  const bool mono = !m.scaleFixed() && camera_.monocular();
  long first = -1;
  size_t non_finite = 0;
  for (const auto& [id, kf] : m.keyframes()) {
    if (kf.bad) continue;
    if (!kf.T_cw.matrix().allFinite()) {  // never a vertex: one NaN would spoil the whole solve
      ++non_finite;
      continue;
    }
    if (first < 0) first = id;
    g.addVertex(id, core::Sim3::fromIsometry(kf.T_cw.inverse()), id == first);
  }
  if (non_finite) core::logWarn("back-end: " + std::to_string(non_finite) + " keyframes of map " + std::to_string(m.id()) + " have a non-finite pose; left out of the pose graph");
  auto relative = [&](long a, long b) { return g.pose(a).inverse() * g.pose(b); };
  const double edge_weight = s.enu_priors.empty() ? 1.0 : s.odometry_weight;
  auto odometrySigmas = [&](Edge& e, double factor) {
    const double len = e.T_from_to.t.norm();
    e.sigma_rot_rad = factor * (params_.odometry_sigma_rot_deg + params_.odometry_sigma_rot_deg_per_m * len) * kDeg;
    e.sigma_trans = factor * (params_.odometry_sigma_trans_m + params_.odometry_sigma_trans_ratio * len);
    e.sigma_log_scale = factor * params_.odometry_sigma_log_scale;
    weightEdge(e, edge_weight);
  };
  std::set<std::pair<long, long>> linked;
  for (const auto& [id, kf] : m.keyframes()) {
    if (kf.bad || kf.parent < 0 || !g.hasVertex(kf.parent) || !g.hasVertex(id)) continue;
    Edge e;
    e.from = kf.parent;
    e.to = id;
    e.T_from_to = relative(kf.parent, id);
    e.kind = EdgeKind::Odometry;
    odometrySigmas(e, 1.0);
    g.addEdge(e);
    linked.insert({std::min(e.from, e.to), std::max(e.from, e.to)});
  }
  for (const auto& [id, kf] : m.keyframes()) {
    if (!params_.covisibility_edges || kf.bad || !g.hasVertex(id)) continue;
    for (const auto& [other, shared] : kf.covisibility) {
      if (other <= id || shared < params_.covisibility_min_points || !g.hasVertex(other)) continue;
      if (!linked.insert({id, other}).second) continue;
      Edge e;
      e.from = id;
      e.to = other;
      e.T_from_to = relative(id, other);
      e.kind = EdgeKind::Covisibility;
      odometrySigmas(e, std::sqrt(static_cast<double>(params_.covisibility_min_points) / shared));
      g.addEdge(e);
    }
  }
  for (size_t k = 0; k < s.loops.size(); ++k) {
    const auto& l = s.loops[k];
    if (!g.hasVertex(l.from) || !g.hasVertex(l.to) || !l.T_from_to.t.allFinite() || !l.T_from_to.R.allFinite()) continue;
    Edge e;
    e.from = l.from;
    e.to = l.to;
    e.T_from_to = l.T_from_to;
    e.kind = EdgeKind::Loop;
    e.tag = static_cast<int>(k);
    e.sigma_rot_rad = params_.loop_sigma_rot_deg * kDeg;
    e.sigma_trans = params_.loop_sigma_trans_m;
    e.sigma_log_scale = params_.loop_sigma_log_scale;
    weightEdge(e, edge_weight);
    g.addEdge(e);
  }
  // GPS priors through the alignment (estimated here the first time from the keyframes' fixes).
  std::vector<GpsPrior> gps;
  for (const auto& [id, info] : s.keyframes) {
    if (!use_gps_ || !info.gps || !g.hasVertex(id)) continue;
    GpsPrior p;
    p.vertex = id;
    p.enu = info.gps->enu;
    p.lever_m = antenna_camera_;
    const double h = std::max(params_.gps_min_sigma_m, info.gps->sigma_m);
    p.sigma_m = Eigen::Vector3d(h, h, h * params_.gps_vertical_sigma_factor);
    gps.push_back(p);
  }
  std::optional<core::Sim3> alignment = s.alignment;
  if (!alignment && static_cast<int>(gps.size()) >= params_.gps_min_keyframes) {
    std::vector<Eigen::Vector3d> src, dst;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : gps) mean += p.enu;
    mean /= static_cast<double>(gps.size());
    double spread = 0;
    for (const auto& p : gps) {
      spread = std::max(spread, (p.enu - mean).norm());
      const core::Sim3& S = g.pose(p.vertex);
      src.push_back(S.t);  // the lever is small against the spread: the first alignment ignores it
      dst.push_back(p.enu);
    }
    // The second principal axis of the fixes: along a straight path the roll about it is free.
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : gps) cov += (p.enu - mean) * (p.enu - mean).transpose();
    cov /= static_cast<double>(gps.size());
    const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvalues();  // ascending
    const double lateral = std::sqrt(std::max(0.0, ev[1]));
    if (spread >= params_.gps_min_spread_m && lateral >= params_.gps_min_lateral_m) {
      // Rigid for a metric (stereo) map; a monocular map takes its scale from GPS.
      alignment = core::umeyama(src, dst, mono);
      if (!std::isfinite(alignment->scale) || alignment->scale <= 0) alignment.reset();
    }
  }
  if (!alignment && s.enu_guess) alignment = s.enu_guess;  // no GPS alignment: the appearance map's initialisation
  if (alignment) {
    g.setAlignment(*alignment);
    for (const auto& p : gps) g.addGps(p);
    for (const auto& [id, p] : s.enu_priors) {
      if (!g.hasVertex(id)) continue;
      GpsPrior q;
      q.vertex = id;
      q.enu = p.enu;
      q.sigma_m = Eigen::Vector3d::Constant(p.sigma_m);
      g.addGps(q);
    }
  }
  for (const auto& [id, p] : s.world_priors)
    if (g.hasVertex(id)) g.addWorldPrior({id, p.position, p.lever_camera, p.sigma});
  for (const auto& [id, p] : s.gravity)
    if (g.hasVertex(id)) g.addGravity({id, p.down_camera, p.sigma_rad});
  if (alignment_out) *alignment_out = alignment;
  return g;
}

void Backend::optimise(int map, const std::string& reason, long at_keyframe, const std::optional<LoopCandidateRecord>& loop) {
  MapState s;  // a copy: the sinks may add priors while the graph is solved
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s = state(map);
    state(map).since_solve = 0;
  }
  OptimisationRecord rec;
  rec.map = map;
  rec.reason = reason;
  rec.at_keyframe = at_keyframe;
  auto t0 = std::chrono::steady_clock::now();
  PoseGraph g;
  std::map<long, Eigen::Isometry3d> base;
  uint64_t generation = 0;
  bool mono = false;
  {
    auto reader = atlas_.read(map);
    mono = !reader->scaleFixed() && camera_.monocular();
    std::optional<core::Sim3> alignment;
    g = buildGraph(*reader, s, &alignment);
    generation = reader->generation();
    for (const auto& [id, kf] : reader->keyframes())
      if (!kf.bad) base[id] = kf.T_cw;
  }
  rec.ms_build = msSince(t0);
  rec.vertices = g.poses().size();
  rec.edges = g.edges().size();
  for (const auto& e : g.edges()) rec.loops += e.kind == EdgeKind::Loop;
  for (const auto& [id, p] : s.enu_priors) rec.enu_priors += g.hasVertex(id) && g.alignment() ? 1 : 0;
  rec.gps_priors = g.gps().size() - rec.enu_priors;
  t0 = std::chrono::steady_clock::now();
  const int new_loop = loop ? static_cast<int>(s.loops.size()) - 1 : -1;
  GraphOptions o = options(mono);
  o.check_loop_tag = new_loop;
  if (!s.enu_priors.empty() && s.enu_scale) o.alignment_scale = true;
  const GraphResult r = g.optimise(o);
  rec.loop_chi2_rise = r.loop_chi2_rise;
  rec.ms_solve = msSince(t0);
  rec.iterations = r.iterations;
  rec.rejected_loops = r.rejected_loops;
  rec.gps_rmse_m = r.gps_rmse_m;
  rec.gps_horizontal_rmse_m = r.gps_horizontal_rmse_m;
  rec.initial_cost = r.initial_cost;
  rec.final_cost = r.final_cost;
  // A solution is applied only when it is one: finite poses with unit rotations, none moved
  // further than a thousand times the graph's extent (a diverged solve, never a correction).
  std::string insane;
  if (r.solved) {
    double extent = 1;
    for (const auto& [id, T] : base) extent = std::max(extent, T.inverse().translation().norm());
    for (const auto& [id, S] : g.poses()) {
      const Eigen::Quaterniond q(S.R);
      if (!S.t.allFinite() || !S.R.allFinite() || std::abs(q.norm() - 1) > 1e-6 || (S.R.transpose() * S.R - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
          S.t.norm() > 1e3 * extent) {
        insane = "keyframe " + std::to_string(id) + " at a non-finite or implausible pose";
        break;
      }
    }
  }
  if (!r.solved || !insane.empty()) {
    core::logWarn("back-end: the pose graph of map " + std::to_string(map) + " was not solved: " + (insane.empty() ? r.message : insane) +
                  "; nothing applied");
    rec.rejected_solution = !insane.empty();
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.optimisations.push_back(rec);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    MapState& live = state(map);
    // Loops the optimiser rejected leave the map's loop list; their records say so.
    for (int tag : r.rejected_loops) {
      const map::LoopConstraint rejected = s.loops.at(static_cast<size_t>(tag));
      auto it = std::find_if(live.loops.begin(), live.loops.end(),
                             [&](const map::LoopConstraint& l) { return l.from == rejected.from && l.to == rejected.to; });
      if (it != live.loops.end()) live.loops.erase(it);
      for (auto& c : stats_.candidates)
        if (c.query == rejected.to && c.match == rejected.from && c.verdict == "accepted") c.verdict = "rejected by the optimiser";
      stats_.loops_rejected_by_optimiser++;
    }
    if (g.alignment()) {
      live.alignment = g.alignment();
      stats_.alignments[map] = *g.alignment();
    }
  }
  t0 = std::chrono::steady_clock::now();
  map::PoseCorrection c;
  c.map = map;
  c.base_generation = generation;
  c.source = reason == "loop" ? "loop" : "backend";
  for (const auto& [id, S] : g.poses()) {
    map::PoseCorrection::Entry en;
    en.T_cw_base = base.at(id);
    en.T_cw = S.isometry().inverse();
    en.scale = mono ? S.scale : 1.0;
    c.keyframes[id] = en;
  }
  const map::CorrectionResult applied = atlas_.apply(c);
  rec.applied = applied.applied;
  if (!applied.applied) core::logWarn("back-end: correction of map " + std::to_string(map) + " not applied: " + applied.reason);
  const bool loop_kept = loop && std::find(r.rejected_loops.begin(), r.rejected_loops.end(), new_loop) == r.rejected_loops.end();
  if (applied.applied && loop && loop_params_.fuse_points && loop_kept) rec.fused_points = fuseLoop(map, *loop);
  rec.ms_apply = msSince(t0);
  if (applied.applied && loop && loop_kept && params_.global_bundle_adjustment) {
    t0 = std::chrono::steady_clock::now();
    const auto inv_sigma2 = tracking::inverseLevelSigma2(orb_);
    auto ba = [&] {
      auto reader = atlas_.read(map);
      return tracking::LocalBAProblem::buildGlobal(*reader, camera_, inv_sigma2, far_disparity_weight_);
    }();
    ba.solve(params_.global_ba_iterations);
    {
      auto writer = atlas_.write(map);
      rec.global_ba_applied = !ba.apply(*writer, orb_).dropped_stale;
    }
    rec.ms_global_ba = msSince(t0);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.optimisations.push_back(rec);
}

size_t Backend::fuseLoop(int map, const LoopCandidateRecord& loop) {
  auto writer = atlas_.write(map);
  map::Map& m = *writer;
  if (!m.hasKeyFrame(loop.query) || !m.hasKeyFrame(loop.match)) return 0;
  std::vector<long> group = m.bestCovisible(loop.match, 10);
  group.insert(group.begin(), loop.match);
  const std::vector<long> points = m.pointsOf(group);
  std::vector<long> targets = m.bestCovisible(loop.query, 10);
  targets.insert(targets.begin(), loop.query);
  const auto inv_sigma2 = tracking::inverseLevelSigma2(orb_);
  size_t fused = 0;
  for (long t : targets) {
    if (m.keyframe(t).bad) continue;
    fused += static_cast<size_t>(tracking::fuse(t, points, m, camera_, orb_, inv_sigma2, 4.0));
  }
  for (long t : targets)
    if (!m.keyframe(t).bad) m.updateConnections(t);
  for (long t : group)
    if (!m.keyframe(t).bad) m.updateConnections(t);
  return fused;
}

void Backend::finish() {
  if (finished_) return;
  finished_ = true;
  if (worker_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      closing_ = true;
    }
    queue_cv_.notify_all();
    worker_.join();
  }
  if (worker_error_) std::rethrow_exception(worker_error_);
  std::vector<int> pending;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [id, s] : states_) {
      bool priors = !s.gravity.empty() || !s.world_priors.empty() || !s.enu_priors.empty();
      for (const auto& [k, info] : s.keyframes) priors = priors || (use_gps_ && info.gps.has_value());
      if (priors && s.since_solve > 0) pending.push_back(id);
    }
  }
  for (int m : pending) optimise(m, "final", -1, std::nullopt);
}

PoseGraph Backend::graph(int map) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = states_.find(map);
  MapState empty;
  auto reader = atlas_.read(map);
  return buildGraph(*reader, it == states_.end() ? empty : it->second, nullptr);
}

BackendStats Backend::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

map::ConstraintResult Backend::addPositionPriors(int map, const std::vector<map::PositionPrior>& priors) {
  std::lock_guard<std::mutex> lock(mutex_);
  map::ConstraintResult r;
  for (const auto& p : priors) {
    if (p.source == "gnss") {
      r.ignored++;
      continue;
    }
    state(map).world_priors[p.keyframe] = p;
    r.accepted++;
  }
  return r;
}

map::ConstraintResult Backend::removePositionPriors(int map, const std::vector<long>& keyframes) {
  std::lock_guard<std::mutex> lock(mutex_);
  map::ConstraintResult r;
  for (long k : keyframes) {
    if (state(map).world_priors.erase(k)) r.accepted++;
    else r.ignored++;
  }
  return r;
}

map::ConstraintResult Backend::addGravityPriors(int map, const std::vector<map::GravityPrior>& priors) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& p : priors) state(map).gravity[p.keyframe] = p;
  return {priors.size(), 0};
}

map::ConstraintResult Backend::addLoops(int map, const std::vector<map::LoopConstraint>& loops) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& l : loops) state(map).loops.push_back(l);
  return {loops.size(), 0};
}

std::optional<core::Sim3> Backend::alignment(int map) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = states_.find(map);
  if (it == states_.end()) return std::nullopt;
  return it->second.alignment;
}

double Backend::msEnuSolves() const {
  std::lock_guard<std::mutex> lock(mutex_);
  double ms = 0;
  for (const auto& o : stats_.optimisations)
    if (o.enu_priors > 0) ms += o.ms_build + o.ms_solve;
  return ms;
}

map::ConstraintResult Backend::addEnuPriors(int map, const map::EnuPriorBatch& batch) {
  std::lock_guard<std::mutex> lock(mutex_);
  MapState& s = state(map);
  map::ConstraintResult r;
  for (const auto& p : batch.priors) {
    if (p.keyframe < 0 || !p.enu.allFinite() || !(p.sigma_m > 0)) {
      ++r.ignored;
      continue;
    }
    s.enu_priors[p.keyframe] = p;
    ++r.accepted;
  }
  if (batch.alignment_guess && !s.alignment) s.enu_guess = batch.alignment_guess;
  s.odometry_weight = batch.odometry_weight;
  s.enu_scale = batch.alignment_scale;
  s.solve_requested = s.solve_requested || batch.solve;
  return r;
}

}  // namespace orbis::backend
