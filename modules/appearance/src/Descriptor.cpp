#include "orbis/appearance/Descriptor.h"

#include <Eigen/Eigenvalues>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>

#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"

namespace orbis::appearance {

int DescriptorSpec::dims() const {
  if (!problem().empty()) return 0;
  if (type == "onnx") return onnx_dims;
  const int cx = width_px / cell_px, cy = height_px / cell_px;
  return (cx - 1) * (cy - 1) * 4 * bins;
}

std::string DescriptorSpec::problem() const {
  if (type != "hog" && type != "onnx") return "descriptor type '" + type + "' is not known (hog, onnx)";
  if (width_px < 16 || height_px < 16 || width_px > 2048 || height_px > 2048) return "descriptor image size outside 16..2048 px";
  if (type == "onnx") {
    if (onnx_file.empty() && onnx_fingerprint.empty()) return "descriptor onnx needs onnx_file (the network's .onnx model)";
    if (onnx_input != "grey" && onnx_input != "bgr" && onnx_input != "rgb") return "onnx_input must be grey, bgr or rgb";
    if (!std::isfinite(onnx_scale) || onnx_scale == 0 || !std::isfinite(onnx_mean)) return "onnx_scale must be finite and non-zero, onnx_mean finite";
    if (onnx_dims < 0) return "onnx output of negative length";
    return "";
  }
  if (cell_px < 4 || bins < 2 || bins > 36) return "HOG cells under 4 px or bins outside 2..36";
  if (width_px / cell_px < 2 || height_px / cell_px < 2) return "the descriptor image holds fewer than 2 x 2 HOG cells";
  return "";
}

std::string DescriptorSpec::text() const {
  char s[400];
  if (type == "onnx")
    std::snprintf(s, sizeof(s), "onnx %s %dx%d %s, fingerprint %s (%d dims)", onnx_file.empty() ? "(model not given)" : onnx_file.c_str(),
                  width_px, height_px, onnx_input.c_str(), onnx_fingerprint.empty() ? "-" : onnx_fingerprint.c_str(), dims());
  else
    std::snprintf(s, sizeof(s), "%s %dx%d, cell %d px, %d bins (%d dims)", type.c_str(), width_px, height_px, cell_px, bins, dims());
  return s;
}

namespace {

/** One loaded network per model file and thread (cv::dnn::Net is not shared between threads). */
struct LoadedNet {
  cv::dnn::Net net;
  std::string fingerprint;
};

std::string fingerprintOf(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw core::InputError(path + ": cannot open the ONNX model (onnx_file)");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.empty()) throw core::InputError(path + ": the ONNX model is empty");
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(core::fnv1a64(bytes.data(), bytes.size())));
  return hex;
}

Eigen::VectorXf runNet(LoadedNet& n, const cv::Mat& image, const DescriptorSpec& spec, const std::string& path) {
  cv::Mat in;
  const bool grey = spec.onnx_input == "grey";
  if (grey) {
    if (image.channels() == 3) cv::cvtColor(image, in, cv::COLOR_BGR2GRAY);
    else if (image.channels() == 4) cv::cvtColor(image, in, cv::COLOR_BGRA2GRAY);
    else in = image;
  } else {
    if (image.channels() == 1) cv::cvtColor(image, in, cv::COLOR_GRAY2BGR);
    else if (image.channels() == 4) cv::cvtColor(image, in, cv::COLOR_BGRA2BGR);
    else in = image;
  }
  cv::Mat small;
  cv::resize(in, small, cv::Size(spec.width_px, spec.height_px), 0, 0, cv::INTER_AREA);
  const cv::Mat blob = cv::dnn::blobFromImage(small, spec.onnx_scale, cv::Size(), cv::Scalar::all(spec.onnx_mean),
                                              spec.onnx_input == "rgb", false, CV_32F);
  cv::Mat out;
  try {
    n.net.setInput(blob);
    out = n.net.forward();
  } catch (const cv::Exception& e) {
    throw core::InputError(path + ": the ONNX model does not run on a " + std::to_string(grey ? 1 : 3) + " x " +
                           std::to_string(spec.height_px) + " x " + std::to_string(spec.width_px) +
                           " input (set image_width_px, image_height_px and onnx_input to what it takes): " +
                           std::string(e.what()).substr(0, 200));
  }
  const cv::Mat flat = out.reshape(1, 1);
  if (flat.empty() || flat.depth() != CV_32F) throw core::InputError(path + ": the ONNX model's first output is empty or not float");
  Eigen::VectorXf v = Eigen::Map<const Eigen::VectorXf>(flat.ptr<float>(), static_cast<Eigen::Index>(flat.total()));
  if (!v.allFinite()) throw core::InputError(path + ": the ONNX model's output is not finite");
  const float norm = v.norm();
  if (norm > 0) v /= norm;
  return v;
}

LoadedNet& loadNet(const std::string& path) {
  thread_local std::map<std::string, LoadedNet> nets;
  auto it = nets.find(path);
  if (it != nets.end()) return it->second;
  LoadedNet n;
  n.fingerprint = fingerprintOf(path);
  try {
    n.net = cv::dnn::readNetFromONNX(path);
  } catch (const cv::Exception& e) {
    throw core::InputError(path + ": not an ONNX model OpenCV's DNN module can load: " + std::string(e.what()).substr(0, 200));
  }
  if (n.net.empty()) throw core::InputError(path + ": the ONNX model has no layers");
  n.net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  n.net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  return nets.emplace(path, std::move(n)).first->second;
}

LoadedNet& netFor(const DescriptorSpec& spec) {
  if (spec.onnx_file.empty())
    throw core::ConfigError("holistic descriptor: the map's ONNX model (fingerprint " + spec.onnx_fingerprint +
                            ") is not given: set onnx_file");
  LoadedNet& n = loadNet(spec.onnx_file);
  if (!spec.onnx_fingerprint.empty() && spec.onnx_fingerprint != n.fingerprint)
    throw core::ConfigError(spec.onnx_file + ": this ONNX model (fingerprint " + n.fingerprint + ") is not the one the appearance map was built with (" +
                            spec.onnx_fingerprint + ")");
  return n;
}

}  // namespace

DescriptorSpec resolveDescriptor(const DescriptorSpec& spec) {
  if (spec.type != "onnx") return spec;
  if (const std::string p = spec.problem(); !p.empty()) throw core::ConfigError("holistic descriptor: " + p);
  LoadedNet& n = netFor(spec);
  DescriptorSpec r = spec;
  r.onnx_fingerprint = n.fingerprint;
  // The output length for this input (it depends on the input's size and channels).
  const cv::Mat blank(spec.height_px, spec.width_px, spec.onnx_input == "grey" ? CV_8UC1 : CV_8UC3, cv::Scalar::all(128));
  const int dims = static_cast<int>(runNet(n, blank, spec, spec.onnx_file).size());
  if (spec.onnx_dims != 0 && spec.onnx_dims != dims)
    throw core::ConfigError(spec.onnx_file + ": the ONNX model gives " + std::to_string(dims) + " numbers, the map's descriptors have " +
                            std::to_string(spec.onnx_dims));
  r.onnx_dims = dims;
  return r;
}

Eigen::VectorXf describeImage(const cv::Mat& image, const DescriptorSpec& spec) {
  if (image.empty()) throw core::InputError("holistic descriptor: empty image");
  if (const std::string p = spec.problem(); !p.empty()) throw core::ConfigError("holistic descriptor: " + p);
  if (spec.type == "onnx") {
    LoadedNet& n = netFor(spec);
    Eigen::VectorXf v = runNet(n, image, spec, spec.onnx_file);
    if (spec.onnx_dims != 0 && v.size() != spec.onnx_dims)
      throw core::InputError(spec.onnx_file + ": the ONNX model gave " + std::to_string(v.size()) + " numbers where " +
                             std::to_string(spec.onnx_dims) + " were expected");
    return v;
  }
  cv::Mat grey;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  else grey = image;
  cv::Mat small;
  cv::resize(grey, small, cv::Size(spec.width_px, spec.height_px), 0, 0, cv::INTER_AREA);
  small.convertTo(small, CV_32F, 1.0 / 255);
  cv::Mat gx, gy;
  cv::Sobel(small, gx, CV_32F, 1, 0, 1);
  cv::Sobel(small, gy, CV_32F, 0, 1, 1);
  const int cx = spec.width_px / spec.cell_px, cy = spec.height_px / spec.cell_px, B = spec.bins;
  // Cell histograms: unsigned orientation (0..180 degrees), magnitude-weighted, linear
  // interpolation between the two nearest bins.
  std::vector<float> cells(static_cast<size_t>(cx * cy * B), 0.f);
  for (int y = 0; y < cy * spec.cell_px; ++y) {
    const float* px = gx.ptr<float>(y);
    const float* py = gy.ptr<float>(y);
    float* row = &cells[static_cast<size_t>((y / spec.cell_px) * cx * B)];
    for (int x = 0; x < cx * spec.cell_px; ++x) {
      const float m = std::sqrt(px[x] * px[x] + py[x] * py[x]);
      if (m <= 0) continue;
      float ang = std::atan2(py[x], px[x]);
      if (ang < 0) ang += static_cast<float>(M_PI);
      if (ang >= static_cast<float>(M_PI)) ang -= static_cast<float>(M_PI);
      const float pos = ang / static_cast<float>(M_PI) * B - 0.5f;
      const int b0 = static_cast<int>(std::floor(pos));
      const float w1 = pos - static_cast<float>(b0);
      float* h = row + (x / spec.cell_px) * B;
      h[(b0 + B) % B] += m * (1 - w1);
      h[(b0 + 1) % B] += m * w1;
    }
  }
  // Blocks of 2 x 2 cells, stride one cell, L2-Hys (normalise, clip at 0.2, normalise).
  Eigen::VectorXf out(spec.dims());
  int o = 0;
  for (int by = 0; by + 1 < cy; ++by)
    for (int bx = 0; bx + 1 < cx; ++bx) {
      float* blk = out.data() + o;
      int k = 0;
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx)
          for (int b = 0; b < B; ++b) blk[k++] = cells[static_cast<size_t>(((by + dy) * cx + bx + dx) * B + b)];
      Eigen::Map<Eigen::VectorXf> v(blk, 4 * B);
      v /= std::sqrt(v.squaredNorm() + 1e-6f);
      v = v.cwiseMin(0.2f);
      v /= std::sqrt(v.squaredNorm() + 1e-6f);
      o += 4 * B;
    }
  out.array() -= out.mean();
  const float n = out.norm();
  if (n > 0) out /= n;
  return out;
}

Eigen::VectorXf Projection::apply(const Eigen::VectorXf& raw) const {
  if (identity()) return raw;
  Eigen::VectorXf p = basis.transpose() * (raw - mean);
  const float n = p.norm();
  if (n > 0) p /= n;
  return p;
}

Projection learnProjection(const Eigen::MatrixXf& raw, int dims) {
  Projection P;
  const int N = static_cast<int>(raw.cols()), d = static_cast<int>(raw.rows());
  // Fewer than two images per axis: principal axes of so few images describe those images, not
  // places (a query's part outside their span is dropped), so the raw descriptors stay.
  if (dims <= 0 || N < 2 * dims) return P;
  const int k = std::min(dims, d);
  P.mean = raw.rowwise().mean();
  const Eigen::MatrixXd X = (raw.colwise() - P.mean).cast<double>();
  Eigen::MatrixXd B(d, k);
  if (N < d) {
    // Through the N x N Gram matrix: X^T X u = s u  ->  X u / sqrt(s) are the principal axes.
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(X.transpose() * X);
    for (int i = 0; i < k; ++i) {
      const int c = N - 1 - i;  // descending
      const double s = std::max(es.eigenvalues()[c], 1e-12);
      B.col(i) = X * es.eigenvectors().col(c) / std::sqrt(s);
    }
  } else {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(X * X.transpose());
    for (int i = 0; i < k; ++i) B.col(i) = es.eigenvectors().col(d - 1 - i);
  }
  // A deterministic sign per axis (eigenvectors are defined up to sign).
  for (int i = 0; i < k; ++i) {
    Eigen::Index m = 0;
    B.col(i).cwiseAbs().maxCoeff(&m);
    if (B(m, i) < 0) B.col(i) = -B.col(i);
  }
  P.basis = B.cast<float>();
  return P;
}

}  // namespace orbis::appearance
