/** \file MultiAgentParams.h
 * [multiagent]: a run over several logs at once (`orbis run -i a.rawlog -i b.rawlog`), after
 * CALC-CSLAM: each log is an agent with its own SLAM system and maps; inter-map loops are found
 * by a holistic descriptor (HOG on a small grey image, the CALC network's target) with an early
 * exit below a cosine threshold, or by bag of words for comparison, then verified by ORB
 * matching (Hamming distance, Lowe's ratio, orientation histogram) and SE3 RANSAC on the two
 * keyframes' stereo points; consistent loops merge the two maps into one frame, and the merged
 * pose graph is optimised at the end.
 */
#pragma once

#include <string>
#include <vector>

#include "orbis/appearance/Descriptor.h"
#include "orbis/core/Params.h"

namespace orbis::multiagent {

struct MultiAgentParams : core::ParamsBase<MultiAgentParams> {
  std::string names;          ///< agent names, comma-separated, in the order of the logs (empty: the logs' file stems)
  std::string stereo_labels;  ///< the stereo camera's label per agent, comma-separated ("" or "-": found by the label scan)
  std::string pose_files;     ///< per agent, comma-separated: TUM vehicle poses as its pose source instead of the tracker ("" or "-": the tracker)
  std::string detector = "holistic";  ///< holistic | bow
  // The holistic descriptor: HOG, or the user's network (CALC's own, exported to ONNX).
  std::string descriptor = "hog";  ///< hog | onnx
  int image_width_px = 160, image_height_px = 120, hog_cell_px = 20, hog_bins = 9;
  std::string onnx_file, onnx_input = "grey";
  double onnx_scale = 1.0 / 255, onnx_mean = 0;
  double min_cosine = 0.80;   ///< early exit: a keyframe whose best cosine is below this is not matched at all
  double min_z = 2.0;         ///< ...nor a candidate whose cosine stands out from the query's cosines to the other maps by fewer standard deviations (0: off)
  int z_min_keyframes = 30;   ///< the standard score once the other maps hold this many keyframes
  bool centred = false;       ///< rank by the cosine of mean-centred descriptors (the mean over every keyframe so far)...
  double min_centred_cosine = 0.5;  ///< ...with this early exit instead of min_cosine
  int centred_min_keyframes = 50;   ///< ...once the index holds this many keyframes (the plain cosine before)
  int candidates = 3;         ///< candidates verified per keyframe (best holistic or bag-of-words score first)
  double bow_min_score = 0.0; ///< bow detector: candidates need at least this score
  // ORB matching and verification.
  double ratio = 0.8;           ///< Lowe's ratio test: best < ratio x second best
  int max_hamming = 64;         ///< ORB distance accepted for a match
  int orientation_bins = 30;    ///< orientation-consistency histogram (ORB-SLAM: 30)
  int ransac_iterations = 300;
  double ransac_chi2 = 5.991;   ///< reprojection error bound in both keyframes (2 DoF 95 %), times the level's sigma^2
  int min_inliers = 40;
  double max_depth_m = 40;      ///< stereo points further than this are not used (their depth is too uncertain)
  // Merging.
  int consistency = 1;          ///< verified loops between two maps, agreeing on their transform, before they merge (see doc/multiagent.md)
  double consistency_m = 1.0;   ///< ... within this translation
  double consistency_deg = 3.0; ///< ... and rotation
  double loop_gate_m = 3.0;     ///< a loop between maps already merged: refused when the merged poses disagree with it by more
  double loop_gate_deg = 5.0;
  bool reach_check = true;      ///< between maps merged already, candidates beyond 2 max_depth_m + loop_gate_m in the merged frame are not matched
  double reach_view_angle_deg = 60;  ///< ... nor those whose view can share no point with the query's (viewsCanShare); 0: distance only
  int loop_edge_min_inliers = 40; ///< inliers a loop between maps already merged needs (the gate checks it too)
  bool joint_optimisation = true;  ///< solve the merged maps' pose graph with every inter-map loop at the end
  int joint_iterations = 100;
  // LiDAR links (RTAB-Map's proximity detection with ICP): in the merged pose graph, scans of
  // the merged agents whose sensors are near in the merged frame are registered by ICP and
  // become loop edges, in either direction of travel (see doc/multiagent.md).
  bool lidar_links = true;
  double lidar_voxel_m = 0.2;          ///< scans voxelised to this
  double lidar_scan_spacing_m = 2.0;   ///< a scan is kept once the vehicle moved this far since the last kept one (memory)
  int lidar_submap_scans = 2;          ///< each scan with this many scans before and after it (the agent's own poses)
  double lidar_link_radius_m = 8.0;    ///< scans this near (sensor positions, merged frame) are paired
  double lidar_link_spacing_m = 8.0;   ///< one link attempt per this much of the querying agent's travel
  double lidar_min_time_gap_s = 30.0;  ///< scans of one agent are paired only this far apart in time (a revisit)
  double lidar_min_inliers = 0.5;      ///< share of the source points paired within lidar_icp_end_m
  double lidar_min_conditioning = 0.02;  ///< smallest over largest eigenvalue of the ICP translation information
  double lidar_icp_start_m = 2.0, lidar_icp_end_m = 0.3;
  double lidar_gate_m = 3.0, lidar_gate_deg = 5.0;  ///< an ICP result this far from the merged poses is refused
  double lidar_sigma_m = 0.05, lidar_sigma_deg = 0.2;  ///< a LiDAR link's weight in the pose graph
  int lidar_rounds = 4;                ///< propose, register and solve this many times (each from the last one's poses)
  // Sequential LiDAR links (LiDAR odometry): each agent's scans registered with its own scan this
  // much travel further on, so that the graph holds the tracker's or odometry's local scale and
  // heading errors to the LiDAR's; 0: revisits and agent pairs only.
  double lidar_sequential_m = 16.0;
  double lidar_sequential_sigma_m = 0.005, lidar_sequential_sigma_deg = 0.05;  ///< their weight in the pose graph
  bool lidar_sequential_replaces_covisibility = true;  ///< a map with sequential links keeps only its spanning tree of visual edges
  // The LiDAR check of a merge: where the merged frame puts two agents' scans together they must
  // register; a merge on a look-alike place leaves most of those pairs refused.
  double merge_check_radius_m = 50.0;    ///< the pairs it judges: within this of the merge loop's two keyframes
  int merge_check_min_pairs = 5;         ///< ...at least this many of them, else it does not judge
  double merge_check_min_share = 0.5;    ///< a merge whose share of registered pairs is below this is suspect
  bool undo_suspect_merges = true;       ///< a suspect merge is undone (the maps go back to their own frames)
  // One map of the merged group (<out>/merged.orbismap).
  bool merged_map = true;         ///< write the merged group as one map: keyframes and points of every agent, duplicates fused
  double fuse_radius_m = 10.0;    ///< keyframes of two agents whose cameras are this close...
  double fuse_angle_deg = 45.0;   ///< ...and look this much alike (optical axes) have their points fused
  int fuse_neighbours = 5;        ///< at most this many such keyframes of the other agents per keyframe
  int seed = 1;

  std::string section() const override { return "multiagent"; }
  std::string description() const override {
    return "Multi-agent runs (CALC-CSLAM): several logs, inter-map loops by holistic descriptor or bag of words, ORB and SE3 verification, map merging";
  }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;
  appearance::DescriptorSpec spec() const { return appearance::descriptorSpecOf(*this); }
  /** The names of `count` agents from their logs (names, else file stems, made unique). */
  std::vector<std::string> agentNames(const std::vector<std::string>& logs) const;
  /** The stereo label of agent `k` ("" = found by the scan). */
  std::string stereoLabel(size_t k) const;
  /** Agent `k`'s pose file ("" = the tracker). */
  std::string poseFile(size_t k) const;
};

}  // namespace orbis::multiagent
