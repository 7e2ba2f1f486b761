#include "orbis/map/Frame.h"

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <utility>

namespace orbis::map {

namespace {
/** Per-keypoint vectors of a fresh frame: no stereo match, no map point. */
void clearPerKeypoint(Frame& frame) {
  const size_t n = frame.size();
  frame.u_right.assign(n, -1.0);
  frame.depth_m.assign(n, -1.0);
  frame.close.assign(n, false);
  frame.map_points.assign(n, -1);
  frame.outlier.assign(n, false);
}

/** One helper thread of the calling thread, kept for its lifetime: the right image's extraction
 * runs there while the caller extracts the left. A thread started per frame (std::async) would
 * cost its start and, above all, fresh thread-local extraction buffers (the blurred pyramid,
 * FAST's keypoints) at every frame: page faults and zeroing of a few MB. */
class Helper {
 public:
  Helper() : thread_([this] { loop(); }) {}
  ~Helper() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  Helper(const Helper&) = delete;
  Helper& operator=(const Helper&) = delete;
  void start(std::function<void()> job) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      job_ = std::move(job);
      done_ = false;
      error_ = nullptr;
    }
    cv_.notify_all();
  }
  /** Waits for the job; rethrows what it threw. */
  void wait() {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait(lock, [this] { return done_; });
    if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
  }

 private:
  void loop() {
    for (;;) {
      std::function<void()> job;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [this] { return stopping_ || job_; });
        if (!job_) return;  // stopping, nothing left
        job = std::move(job_);
        job_ = nullptr;
      }
      std::exception_ptr error;
      try {
        job();
      } catch (...) {
        error = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        error_ = error;
        done_ = true;
      }
      cv_.notify_all();
    }
  }
  std::mutex mutex_;
  std::condition_variable cv_;
  std::function<void()> job_;
  bool done_ = true, stopping_ = false;
  std::exception_ptr error_;
  std::thread thread_;  // last: started once the members above exist
};
}  // namespace

void Frame::buildGrid(const Camera& cam) {
  grid.assign(kGridCols * kGridRows, {});
  grid_cell_w = static_cast<double>(cam.width) / kGridCols;
  grid_cell_h = static_cast<double>(cam.height) / kGridRows;
  for (int i = 0; i < static_cast<int>(size()); ++i) {
    const auto& p = features.keypoints[static_cast<size_t>(i)].pt;
    const int c = std::clamp(static_cast<int>(p.x / grid_cell_w), 0, kGridCols - 1);
    const int r = std::clamp(static_cast<int>(p.y / grid_cell_h), 0, kGridRows - 1);
    grid[static_cast<size_t>(r * kGridCols + c)].push_back(i);
  }
}

std::vector<int> featuresInGrid(const std::vector<std::vector<int>>& grid, double grid_cell_w, double grid_cell_h,
                                const std::vector<cv::KeyPoint>& keypoints, double u, double v, double radius,
                                int min_level, int max_level) {
  std::vector<int> out;
  if (grid.empty()) return out;
  const int c0 = std::max(0, static_cast<int>(std::floor((u - radius) / grid_cell_w)));
  const int c1 = std::min(Frame::kGridCols - 1, static_cast<int>(std::floor((u + radius) / grid_cell_w)));
  const int r0 = std::max(0, static_cast<int>(std::floor((v - radius) / grid_cell_h)));
  const int r1 = std::min(Frame::kGridRows - 1, static_cast<int>(std::floor((v + radius) / grid_cell_h)));
  for (int r = r0; r <= r1; ++r)
    for (int c = c0; c <= c1; ++c)
      for (int i : grid[static_cast<size_t>(r * Frame::kGridCols + c)]) {
        const auto& k = keypoints[static_cast<size_t>(i)];
        if (min_level >= 0 && k.octave < min_level) continue;
        if (max_level >= 0 && k.octave > max_level) continue;
        const double du = k.pt.x - u, dv = k.pt.y - v;
        if (du * du + dv * dv <= radius * radius) out.push_back(i);
      }
  return out;
}

std::vector<int> Frame::featuresInArea(double u, double v, double radius, int min_level, int max_level) const {
  return featuresInGrid(grid, grid_cell_w, grid_cell_h, features.keypoints, u, v, radius, min_level, max_level);
}

void Frame::computeBow(const features::Vocabulary& voc) {
  if (!bow.empty() || size() == 0) return;
  bow = voc.transform(features.descriptors, &fv, 2);
}

Eigen::Vector3d Frame::unprojectCamera(int i, const Camera& cam) const {
  const auto& p = features.keypoints[static_cast<size_t>(i)].pt;
  const double z = depth_m[static_cast<size_t>(i)];
  return {(p.x - cam.cx) * z / cam.fx, (p.y - cam.cy) * z / cam.fy, z};
}

void shiftDisparities(const std::vector<cv::KeyPoint>& keypoints, std::vector<double>& u_right, std::vector<double>& depth_m,
                      double delta_px) {
  if (delta_px == 0) return;
  for (size_t i = 0; i < u_right.size() && i < keypoints.size() && i < depth_m.size(); ++i) {
    if (u_right[i] < 0) continue;
    const double d = keypoints[i].pt.x - u_right[i];
    if (!(d > 0) || !(d + delta_px > 0) || !(depth_m[i] > 0)) {
      u_right[i] = -1, depth_m[i] = -1;
      continue;
    }
    depth_m[i] *= d / (d + delta_px);
    u_right[i] -= delta_px;
    if (u_right[i] < 0) u_right[i] = -1, depth_m[i] = -1;  // would read as "unmatched" anyway
  }
}

Frame makeStereoFrame(long id, double time_s, const cv::Mat& left, const cv::Mat& right, const Camera& cam,
                      const features::OrbExtractor& orb, const features::StereoMatcher& stereo, double* extract_ms,
                      double* stereo_ms) {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  thread_local Helper helper;
  features::OrbFeatures right_features;
  helper.start([&] { right_features = orb.extract(right); });
  Frame frame;
  frame.id = id;
  frame.time_s = time_s;
  try {
    frame.features = orb.extract(left);
  } catch (...) {
    helper.wait();  // the job refers to this frame's locals
    throw;
  }
  helper.wait();
  const auto& left_pyr = frame.features.pyramid;
  const auto& right_pyr = right_features.pyramid;
  const auto t1 = clock::now();
  clearPerKeypoint(frame);
  for (const auto& m : stereo.match(frame.features, right_features, left_pyr, right_pyr, cam.fx, cam.baseline_m)) {
    frame.u_right[static_cast<size_t>(m.left)] = m.u_right;
    frame.depth_m[static_cast<size_t>(m.left)] = m.depth_m;
    frame.close[static_cast<size_t>(m.left)] = m.close;
  }
  frame.disparity_offset_px = stereo.params().disparity_offset_px;
  frame.buildGrid(cam);
  frame.features.pyramid.clear();  // not needed after stereo matching; frames are copied around
  frame.left = left;
  frame.right = right;
  const auto t2 = clock::now();
  if (extract_ms) *extract_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  if (stereo_ms) *stereo_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();
  return frame;
}

Frame makeMonoFrame(long id, double time_s, const cv::Mat& image, const Camera& cam,
                    const features::OrbExtractor& orb, double* extract_ms) {
  const auto t0 = std::chrono::steady_clock::now();
  Frame frame;
  frame.id = id;
  frame.time_s = time_s;
  frame.features = orb.extract(image);
  frame.features.pyramid.clear();
  frame.left = image;
  clearPerKeypoint(frame);
  frame.buildGrid(cam);
  if (extract_ms) *extract_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return frame;
}

}  // namespace orbis::map
