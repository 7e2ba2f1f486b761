/** \file Descriptor.h
 * Holistic image descriptors for appearance maps: one vector per image that stays close under
 * another illumination. "hog": histograms of oriented gradients on a small grey image (the CALC
 * descriptor's training target): unsigned orientation bins per cell, blocks of 2 x 2 cells with
 * L2-Hys normalisation (so a change of contrast or a brighter sun changes little), then the
 * whole vector centred and normalised. An appearance map may add a PCA projection learnt on its
 * own images (fewer dimensions: a faster l1 query, and the map's common component removed);
 * queries go through the same projection, which the map file stores.
 */
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <string>

#include "orbis/core/Params.h"

namespace orbis::appearance {

/** What a descriptor is; stored in the map file so queries are computed the same way.
 *
 * "onnx": a network the user gives (NetVLAD- or CALC-style), run by OpenCV's DNN module. The
 * image is resized to width_px x height_px, made grey, BGR or RGB (`onnx_input`), turned into
 * (pixel - onnx_mean) * onnx_scale, and the network's first output, flattened and normalised to
 * unit length, is the descriptor. The map stores the model's fingerprint (FNV-1a of its bytes),
 * so queries are never described by another network. */
struct DescriptorSpec {
  std::string type = "hog";  ///< "hog" | "onnx"
  int width_px = 160, height_px = 120;  ///< the image the descriptor is computed on
  int cell_px = 20;  ///< hog
  int bins = 9;      ///< hog
  std::string onnx_file;         ///< onnx: the model (.onnx)
  std::string onnx_input = "grey";  ///< onnx: grey | bgr | rgb
  double onnx_scale = 1.0 / 255;    ///< onnx: multiplies (pixel - mean)
  double onnx_mean = 0;             ///< onnx: subtracted from every channel (0..255 units)
  /** onnx: filled by resolveDescriptor (the model's fingerprint and output length); a spec
   * from a map file carries the map's. */
  std::string onnx_fingerprint;
  int onnx_dims = 0;
  /** The same descriptor (the model file's path may differ: the fingerprint decides). */
  bool operator==(const DescriptorSpec& o) const {
    if (type != o.type || width_px != o.width_px || height_px != o.height_px) return false;
    if (type == "onnx")
      return onnx_input == o.onnx_input && onnx_scale == o.onnx_scale && onnx_mean == o.onnx_mean &&
             onnx_fingerprint == o.onnx_fingerprint;
    return cell_px == o.cell_px && bins == o.bins;
  }
  /** Length of the raw descriptor (onnx: 0 until resolved). */
  int dims() const;
  std::string text() const;  ///< "hog 160x120 cell 16 px, 9 bins (1,260 dims)"
  /** Empty when usable, else why not (sizes, cells that do not fit, no model). */
  std::string problem() const;
};

/** The spec of a params section with the descriptor keys ([appearance] and [multiagent] both
 * have them, under the same names). */
template <class Params>
DescriptorSpec descriptorSpecOf(const Params& p) {
  DescriptorSpec d;
  d.type = p.descriptor;
  d.width_px = p.image_width_px;
  d.height_px = p.image_height_px;
  d.cell_px = p.hog_cell_px;
  d.bins = p.hog_bins;
  d.onnx_file = p.onnx_file;
  d.onnx_input = p.onnx_input;
  d.onnx_scale = p.onnx_scale;
  d.onnx_mean = p.onnx_mean;
  return d;
}

/** An onnx spec with the model loaded: its fingerprint and output length filled (core::InputError
 * naming the file when it cannot be read or run, or gives no finite output; core::ConfigError
 * when the spec already carries another model's fingerprint). A hog spec comes back unchanged. */
DescriptorSpec resolveDescriptor(const DescriptorSpec& spec);

/** The raw descriptor of an image (grey or colour, any size): unit norm, `spec.dims()` long.
 * core::InputError for an empty image. */
Eigen::VectorXf describeImage(const cv::Mat& image, const DescriptorSpec& spec);

/** A linear projection learnt on a set of descriptors (PCA): x -> normalise(B^T (x - mean)). */
struct Projection {
  Eigen::VectorXf mean;  ///< raw dims (empty: identity)
  Eigen::MatrixXf basis; ///< raw dims x output dims, orthonormal columns
  bool identity() const { return basis.size() == 0; }
  int outputDims(int raw_dims) const { return identity() ? raw_dims : static_cast<int>(basis.cols()); }
  Eigen::VectorXf apply(const Eigen::VectorXf& raw) const;
};

/** PCA of the columns of `raw` (dims x N) keeping `dims` components; identity when `dims` is 0
 * or the map has fewer than 2 x dims images. Deterministic (eigen-decomposition of the Gram or
 * covariance matrix, a fixed sign per axis). */
Projection learnProjection(const Eigen::MatrixXf& raw, int dims);

}  // namespace orbis::appearance
