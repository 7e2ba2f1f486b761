/** \file AppearanceParams.h
 * [appearance]: building appearance maps (`orbis appearance build`) and using one in a run
 * (`map_file` turns it on for `orbis run`): place recognition, initialisation of the
 * map-to-SLAM alignment and the place-recognition terms of the back-end's graph.
 */
#pragma once

#include <string>

#include "orbis/appearance/Descriptor.h"
#include "orbis/appearance/GeoAlignment.h"
#include "orbis/appearance/PlaceRecognition.h"
#include "orbis/core/Params.h"

namespace orbis::appearance {

struct AppearanceParams : core::ParamsBase<AppearanceParams> {
  std::string map_file;  ///< .appmap to use in `orbis run` (empty: off)
  // Building: the descriptor (stored in the map; a run uses the map's own).
  std::string descriptor = "hog";
  int image_width_px = 160, image_height_px = 120, hog_cell_px = 20, hog_bins = 9;
  std::string onnx_file;  ///< descriptor = onnx: the model; also the model a run's onnx map is queried with
  std::string onnx_input = "grey";
  double onnx_scale = 1.0 / 255, onnx_mean = 0;
  int pca_dims = 128;
  // Place recognition.
  std::string method = "l1";
  double l1_lambda = 0.05;
  int l1_max_iterations = 8;
  int l1_working_set = 256;
  bool l1_error_part = true;
  int history_keyframes = 5;
  int query_rotations = 1;  ///< 1, 2 (0 and 180 degrees: nadir lawnmower surveys) or 4
  double min_score = 0.15;
  // Initialisation of the alignment.
  int init_min_matches = 50;
  double init_min_singular_ratio = 0.1;
  int init_ransac_iterations = 1000;
  double init_inlier_m = 10;
  double init_min_inlier_ratio = 0.4;
  double init_scale_min = 0.8, init_scale_max = 1.25;
  double init_max_rival_ratio = 0.6;
  int seed = 1;
  // Fusion.
  double prior_sigma_m = 5;      ///< sigma of a place-recognition term at score 1 (divided by sqrt(lambda_1 x score))
  double lambda_1 = 1.0;         ///< weight of the place-recognition terms
  double lambda_2 = 1.0;         ///< weight of the odometry and loop terms of a map with place-recognition terms
  double blend_radius_m = 15;    ///< l1: the position is the coefficient-weighted mean of the combined images within this of the match (0: the match's)
  bool estimate_scale = true;    ///< the map-to-SLAM alignment's scale is estimated, also for stereo (a rig's calibration error)
  double gate_m = 25;            ///< after initialisation: a recognition further than this from the keyframe's aligned position is not a term
  int optimise_every_keyframes = 0;

  std::string section() const override { return "appearance"; }
  std::string description() const override {
    return "Appearance maps (AGA-SLAM): holistic descriptors of geo-tagged images, l1 place recognition, map-to-SLAM alignment, fusion";
  }
  void describe(core::ParamTable& t) override;
  void checkConsistency(std::vector<std::string>& problems) const override;

  DescriptorSpec spec() const { return descriptorSpecOf(*this); }
  RecognizerOptions recognizer() const {
    RecognizerOptions r;
    r.method = method;
    r.l1.lambda = l1_lambda;
    r.l1.max_iterations = l1_max_iterations;
    r.l1.error_part = l1_error_part;
    r.l1.working_set = l1_working_set;
    r.history_keyframes = history_keyframes;
    return r;
  }
  AlignmentOptions alignment() const {
    AlignmentOptions a;
    a.min_matches = init_min_matches;
    a.min_singular_ratio = init_min_singular_ratio;
    a.ransac_iterations = init_ransac_iterations;
    a.inlier_m = init_inlier_m;
    a.min_inlier_ratio = init_min_inlier_ratio;
    a.scale_min = init_scale_min;
    a.scale_max = init_scale_max;
    a.max_rival_ratio = init_max_rival_ratio;
    a.with_scale = true;  // (a stereo map's alignment is refitted rigid when estimate_scale is off)
    a.seed = static_cast<uint64_t>(seed);
    return a;
  }
};

}  // namespace orbis::appearance
