#include "orbis/multiagent/MultiAgentParams.h"

#include <filesystem>
#include <set>

#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"

namespace orbis::multiagent {

void MultiAgentParams::describe(core::ParamTable& t) {
  t.add("names", names, "agent names, comma-separated, in the order of the -i logs (empty: the logs' file stems); outputs go to <out>/agents/<name>/");
  t.add("stereo_labels", stereo_labels, "the stereo camera's sensor label per agent, comma-separated in the order of the logs (empty or -: found by the label scan)");
  t.add("pose_files", pose_files,
        "per agent, comma-separated in the order of the logs: TUM poses of the vehicle (external odometry, e.g. the simulator's "
        "<stem>_odometry.tum or orbis inspect's odometry_<label>.tum) as that agent's pose source instead of the tracker "
        "([tracking] pose_source = file); empty or -: the tracker");
  t.add("detector", detector, "inter-map loop candidates: holistic (HOG cosine with an early exit, CALC-CSLAM) or bow (bag-of-words score, for comparison)")
      .oneOf({"holistic", "bow"});
  t.add("descriptor", descriptor,
        "holistic descriptor: hog (histograms of oriented gradients, the CALC network's training target) or onnx (a network the user "
        "gives, e.g. CALC itself exported to ONNX, run by OpenCV's DNN module; min_cosine is then the network's own threshold)")
      .oneOf({"hog", "onnx"});
  t.add("image_width_px", image_width_px, "holistic descriptor: the image it is computed on, width (CALC: 160)").range(16, 2048);
  t.add("image_height_px", image_height_px, "... and height (CALC: 120)").range(16, 2048);
  t.add("hog_cell_px", hog_cell_px, "HOG cell size").range(4, 512);
  t.add("hog_bins", hog_bins, "HOG orientation bins").range(2, 36);
  t.add("onnx_file", onnx_file, "onnx: the network (.onnx); its first output, flattened and normalised, is the descriptor");
  t.add("onnx_input", onnx_input, "onnx: the network's input channels: grey, bgr or rgb").oneOf({"grey", "bgr", "rgb"});
  t.add("onnx_scale", onnx_scale, "onnx: the input is (pixel - onnx_mean) x onnx_scale, pixels 0..255");
  t.add("onnx_mean", onnx_mean, "onnx: subtracted from every channel before scaling");
  t.add("min_cosine", min_cosine, "holistic: a keyframe whose best cosine similarity to another map's keyframes is below this is not ORB-matched (the early exit)").range(-1, 1);
  t.add("min_z", min_z,
        "holistic: a candidate must also stand out from the query's cosines to every keyframe of the other maps, (cosine - mean) / "
        "sd >= this (a standard score: where every street looks alike to the descriptor, the best cosine alone says little); 0 = off")
      .range(0, 100);
  t.add("z_min_keyframes", z_min_keyframes, "holistic: the standard score is used once the other maps hold this many keyframes (before: the cosine alone)")
      .min(2);
  t.add("centred", centred,
        "holistic: rank by the cosine of mean-centred descriptors (the mean over every keyframe of every agent so far): what all "
        "places share is taken out of the score");
  t.add("min_centred_cosine", min_centred_cosine, "centred: the early exit (in place of min_cosine)").range(-1, 1);
  t.add("centred_min_keyframes", centred_min_keyframes, "centred: from this many keyframes in the index on (the plain cosine before)").min(1);
  t.add("candidates", candidates, "candidates verified per keyframe, best score first").range(1, 50);
  t.add("bow_min_score", bow_min_score, "bow: the least bag-of-words score of a candidate").range(0, 1);
  t.add("ratio", ratio, "ORB matching: Lowe's ratio test (best < ratio x second best)").range(0.1, 1.0);
  t.add("max_hamming", max_hamming, "ORB matching: the largest Hamming distance of a match").range(1, 256);
  t.add("orientation_bins", orientation_bins, "ORB matching: bins of the orientation-consistency histogram (the three largest are kept)").range(3, 360);
  t.add("ransac_iterations", ransac_iterations, "SE3 RANSAC iterations on the matched stereo points").range(1, 100000);
  t.add("ransac_chi2", ransac_chi2, "RANSAC inlier bound on the reprojection error in both keyframes, in level sigma^2 (2 DoF 95 %: 5.991)").min(0.01);
  t.add("min_inliers", min_inliers, "inliers a verified inter-map loop needs").range(6, 100000);
  t.add("max_depth_m", max_depth_m, "stereo points further than this are not used in the verification").min(0.1);
  t.add("consistency", consistency, "verified loops between two maps, agreeing on their transform, before the maps are merged").range(1, 100);
  t.add("consistency_m", consistency_m, "... agreeing within this translation").min(0.0);
  t.add("consistency_deg", consistency_deg, "... and this rotation").min(0.0);
  t.add("loop_gate_m", loop_gate_m, "a loop between maps merged already is refused when the merged poses disagree with it by more than this").min(0.0);
  t.add("loop_gate_deg", loop_gate_deg, "... or this rotation").min(0.0);
  t.add("reach_check", reach_check,
        "between maps merged already, a candidate whose camera is farther from the query's in the merged frame than 2 x max_depth_m "
        "+ loop_gate_m is not ORB-matched (no verification could give a loop the gate accepts) and the next best takes its place");
  t.add("reach_view_angle_deg", reach_view_angle_deg,
        "reach check: nor is a candidate whose view, in the merged frame, can share no point with the query's: none within "
        "max_depth_m of both cameras, in both fields of view, seen from directions at most this far apart (ORB-SLAM's 60 deg), "
        "with loop_gate_m / loop_gate_deg of slack; 0: distance only")
      .range(0, 180);
  t.add("loop_edge_min_inliers", loop_edge_min_inliers,
        "RANSAC inliers a loop between two maps already merged needs (it must also agree with the merged poses: loop_gate_m/deg)")
      .range(6, 100000);
  t.add("joint_optimisation", joint_optimisation, "at the end, solve the pose graph of merged maps with every accepted inter-map loop");
  t.add("joint_iterations", joint_iterations, "solver iterations of that pose graph").range(1, 10000);
  t.add("lidar_links", lidar_links,
        "joint optimisation: register the merged agents' LiDAR scans that are near in the merged frame by point-to-plane ICP and add "
        "them as loop edges (RTAB-Map's proximity links; any direction of travel); agents without a LiDAR have none");
  t.add("lidar_voxel_m", lidar_voxel_m, "LiDAR links: scans voxelised to this").range(0.01, 5);
  t.add("lidar_scan_spacing_m", lidar_scan_spacing_m,
        "LiDAR links: a scan is kept once the vehicle has moved this far since the last kept one (a 10 Hz LiDAR at 10 m/s keeps one "
        "in two; memory)")
      .range(0, 100);
  t.add("lidar_submap_scans", lidar_submap_scans, "LiDAR links: each scan registered with this many of its agent's scans before and after it").range(0, 20);
  t.add("lidar_link_radius_m", lidar_link_radius_m, "LiDAR links: scans whose sensors are this near in the merged frame are paired").range(0.1, 100);
  t.add("lidar_link_spacing_m", lidar_link_spacing_m, "LiDAR links: one attempt per this much of the querying agent's travel").range(0, 1000);
  t.add("lidar_min_time_gap_s", lidar_min_time_gap_s, "LiDAR links: two scans of one agent are paired only this far apart in time").min(0.0);
  t.add("lidar_min_inliers", lidar_min_inliers, "LiDAR links: share of the source points ICP pairs within lidar_icp_end_m").range(0, 1);
  t.add("lidar_min_conditioning", lidar_min_conditioning,
        "LiDAR links: smallest over largest eigenvalue of the ICP's translation information (a flat street leaves the motion along "
        "it free: refused)")
      .range(0, 1);
  t.add("lidar_icp_start_m", lidar_icp_start_m, "LiDAR links: ICP pairing distance of the first iteration").range(0.05, 20);
  t.add("lidar_icp_end_m", lidar_icp_end_m, "LiDAR links: ... shrinking to this").range(0.01, 20);
  t.add("lidar_gate_m", lidar_gate_m, "LiDAR links: an ICP result this far from the merged poses is refused").min(0.0);
  t.add("lidar_gate_deg", lidar_gate_deg, "LiDAR links: ... or rotated this much from them").min(0.0);
  t.add("lidar_sigma_m", lidar_sigma_m, "LiDAR links: translation sigma of the edge").min(1e-4);
  t.add("lidar_sigma_deg", lidar_sigma_deg, "LiDAR links: rotation sigma of the edge").min(1e-4);
  t.add("lidar_sequential_m", lidar_sequential_m,
        "LiDAR links: each agent's scan is also registered with its own scan this much travel further on (LiDAR odometry; the same "
        "ICP checks), so that the graph holds the pose source's local scale and heading errors to the LiDAR's; 0: revisits and "
        "agent pairs only")
      .range(0, 1000);
  t.add("lidar_sequential_sigma_m", lidar_sequential_sigma_m, "LiDAR links: translation sigma of a sequential link").min(1e-4);
  t.add("lidar_sequential_sigma_deg", lidar_sequential_sigma_deg, "LiDAR links: rotation sigma of a sequential link").min(1e-4);
  t.add("lidar_sequential_replaces_covisibility", lidar_sequential_replaces_covisibility,
        "LiDAR links: in the joint graph, a map with sequential links keeps its spanning tree of visual edges but not its "
        "covisibility edges (they repeat the pose source's local scale error once per pair of keyframes and outweigh the LiDAR)");
  t.add("lidar_rounds", lidar_rounds, "LiDAR links: propose, register and solve this many times (each from the last one's poses)").range(1, 10);
  t.add("merge_check_radius_m", merge_check_radius_m,
        "LiDAR check of a merge: it judges the first LiDAR round's pairs of the merge loop's two agents within this of the loop's two "
        "keyframes (farther away, drift rather than the merge decides whether they register)")
      .min(1.0);
  t.add("merge_check_min_pairs", merge_check_min_pairs, "LiDAR check of a merge: it judges only with at least this many such pairs").min(1);
  t.add("merge_check_min_share", merge_check_min_share,
        "LiDAR check of a merge: below this share of those pairs registered, the merge is suspect (it may join two look-alike places)")
      .range(0, 1);
  t.add("undo_suspect_merges", undo_suspect_merges,
        "LiDAR check of a merge: undo a suspect merge, moving the moved map back to its own frame and dropping the loops between the "
        "two (only where the group was formed by one merge; else it is reported only)");
  t.add("merged_map", merged_map,
        "write the merged group as one map, <out>/merged.orbismap (orbis localize, orbis inspect): every agent's keyframes and "
        "points, duplicate points fused across agents, covisibility and spanning tree rebuilt from the shared points");
  t.add("fuse_radius_m", fuse_radius_m, "merged map: keyframes of two agents whose cameras are this close have their points fused...").range(0.1, 1000);
  t.add("fuse_angle_deg", fuse_angle_deg, "...when their optical axes differ by at most this").range(1, 180);
  t.add("fuse_neighbours", fuse_neighbours, "merged map: at most this many such keyframes of the other agents per keyframe").range(1, 100);
  t.add("seed", seed, "RANSAC seed (runs are deterministic)");
}

void MultiAgentParams::checkConsistency(std::vector<std::string>& problems) const {
  if (const auto p = spec().problem(); !p.empty()) problems.push_back("holistic descriptor: " + p);
  if (lidar_icp_end_m > lidar_icp_start_m)
    problems.push_back("lidar_icp_end_m = " + std::to_string(lidar_icp_end_m) + " is above lidar_icp_start_m = " +
                       std::to_string(lidar_icp_start_m) + " (the pairing distance shrinks)");
}

std::vector<std::string> MultiAgentParams::agentNames(const std::vector<std::string>& logs) const {
  std::vector<std::string> given;
  if (!core::trim(names).empty())
    for (const auto& n : core::split(names, ",")) given.push_back(core::trim(n));
  if (!given.empty() && given.size() != logs.size())
    throw core::ConfigError("[multiagent] names = " + names + ": " + std::to_string(given.size()) + " names for " + std::to_string(logs.size()) + " logs");
  std::vector<std::string> out;
  std::set<std::string> seen;
  for (size_t k = 0; k < logs.size(); ++k) {
    std::string n = given.empty() ? std::filesystem::path(logs[k]).stem().string() : given[k];
    if (n.empty() || n.find_first_of("/\\") != std::string::npos || n == "." || n == "..")
      throw core::ConfigError("[multiagent] names: \"" + n + "\" cannot name a folder");
    if (!given.empty() && seen.count(n)) throw core::ConfigError("[multiagent] names: \"" + n + "\" is given twice");
    const std::string base = n;
    for (int i = 2; seen.count(n); ++i) n = base + "_" + std::to_string(i);
    seen.insert(n);
    out.push_back(n);
  }
  return out;
}

namespace {
std::string nth(const std::string& list, size_t k) {
  if (core::trim(list).empty()) return {};
  const auto items = core::split(list, ",");
  if (k >= items.size()) return {};
  const std::string v = core::trim(items[k]);
  return v == "-" ? std::string() : v;
}
}  // namespace

std::string MultiAgentParams::poseFile(size_t k) const { return nth(pose_files, k); }

std::string MultiAgentParams::stereoLabel(size_t k) const { return nth(stereo_labels, k); }

}  // namespace orbis::multiagent
