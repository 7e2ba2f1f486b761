#include "orbis/appearance/AppearanceParams.h"

namespace orbis::appearance {

void AppearanceParams::describe(core::ParamTable& t) {
  t.add("map_file", map_file, "appearance map (.appmap, from orbis appearance build) used by orbis run; empty: off");
  t.add("descriptor", descriptor,
        "holistic descriptor of a new map: hog (histograms of oriented gradients on a small grey image) or onnx (a network the user "
        "gives, run by OpenCV's DNN module: NetVLAD- or CALC-style; the map stores the model's fingerprint)")
      .oneOf({"hog", "onnx"});
  t.add("image_width_px", image_width_px, "the grey image the descriptor is computed on: width").range(16, 2048);
  t.add("image_height_px", image_height_px, "... and height").range(16, 2048);
  t.add("hog_cell_px", hog_cell_px, "HOG cell size (blocks of 2 x 2 cells, stride one cell)").range(4, 512);
  t.add("hog_bins", hog_bins, "HOG orientation bins over 0..180 degrees").range(2, 36);
  t.add("onnx_file", onnx_file,
        "onnx: the network (.onnx) that describes an image of image_width_px x image_height_px; its first output, flattened and "
        "normalised, is the descriptor; a run on an onnx map queries with this file (it must be the map's model)");
  t.add("onnx_input", onnx_input, "onnx: the network's input channels: grey (1), bgr or rgb (3)").oneOf({"grey", "bgr", "rgb"});
  t.add("onnx_scale", onnx_scale, "onnx: the input is (pixel - onnx_mean) x onnx_scale, pixels 0..255");
  t.add("onnx_mean", onnx_mean, "onnx: subtracted from every channel before scaling");
  t.add("pca_dims", pca_dims, "a new map's descriptors projected on this many principal axes of its own images, when it has at least twice as many (0: raw)").range(0, 4096);
  t.add("method", method, "place recognition: l1 (homotopy on [I D], the largest map coefficient) or cosine (brute-force top-1)")
      .oneOf({"l1", "cosine"});
  t.add("l1_lambda", l1_lambda, "l1: the regularisation where the homotopy path stops (unit-norm descriptors)").range(1e-6, 1);
  t.add("l1_max_iterations", l1_max_iterations, "l1: support changes at most per query").range(1, 1000);
  t.add("l1_working_set", l1_working_set,
        "l1: on a map of more entries, the path is followed over this many of the most correlated ones and checked against the whole map "
        "(the same solution; entries that break the check join); 0: the whole map at every step")
      .min(0);
  t.add("l1_error_part", l1_error_part, "l1: the noise-aware form [I D] (false: D alone)");
  t.add("history_keyframes", history_keyframes, "n_s: a keyframe's score is weighted by the mean similarity of this many previous queries")
      .range(0, 1000);
  t.add("query_rotations", query_rotations,
        "each query also turned: 1 (no), 2 (0 and 180 degrees: nadir photos of a lawnmower survey) or 4 (every 90 degrees)")
      .range(1, 4);
  t.add("min_score", min_score, "recognitions scoring less are not used").range(0, 1);
  t.add("init_min_matches", init_min_matches, "tau_k: recognised keyframes before the alignment is initialised").min(3);
  t.add("init_min_singular_ratio", init_min_singular_ratio, "second / first singular value of the keyframe path at least this (not a line)")
      .range(0, 1);
  t.add("init_ransac_iterations", init_ransac_iterations, "RANSAC samples of 3 score-weighted pairs").range(1, 1000000);
  t.add("init_inlier_m", init_inlier_m, "a pair agrees with a hypothesis within this distance").min(0, false);
  t.add("init_min_inlier_ratio", init_min_inlier_ratio, "share of the pairs that must agree").range(0, 1);
  t.add("init_scale_min", init_scale_min, "accepted scale of the alignment: at least").min(0, false);
  t.add("init_scale_max", init_scale_max, "... and at most").min(0, false);
  t.add("init_max_rival_ratio", init_max_rival_ratio, "refused when a distinct alignment has this share of the best one's support (aliasing)")
      .range(0, 1);
  t.add("seed", seed, "RANSAC seed").min(0);
  t.add("prior_sigma_m", prior_sigma_m, "sigma of a place-recognition term at score 1 (sigma / sqrt(lambda_1 x score))").min(0, false);
  t.add("lambda_1", lambda_1, "weight of the place-recognition terms in the graph").min(0, false);
  t.add("lambda_2", lambda_2, "weight of the odometry and loop terms of a map with place-recognition terms").min(0, false);
  t.add("blend_radius_m", blend_radius_m,
        "l1: a place's position is the coefficient-weighted mean of the images the query combines within this distance of the match (0: the match's own)")
      .min(0);
  t.add("estimate_scale", estimate_scale,
        "estimate the scale of the map-to-SLAM alignment, also for a stereo map (whose scale is off by its rig's calibration error); false: rigid for stereo");
  t.add("gate_m", gate_m, "after initialisation, a recognition further than this from the keyframe's aligned position is not used").min(0, false);
  t.add("optimise_every_keyframes", optimise_every_keyframes,
        "also solve the graph (and correct the live map) after this many new place-recognition terms; 0: once, at the end")
      .min(0);
}

void AppearanceParams::checkConsistency(std::vector<std::string>& problems) const {
  if (query_rotations == 3) problems.push_back("[appearance] query_rotations must be 1, 2 or 4");
  if (init_scale_min > init_scale_max) problems.push_back("[appearance] init_scale_min is above init_scale_max");
  if (const std::string p = spec().problem(); !p.empty()) problems.push_back("[appearance] " + p);
}

}  // namespace orbis::appearance
