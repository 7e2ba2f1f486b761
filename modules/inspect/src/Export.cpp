#include <mrpt/img/CImage.h>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationStereoImages.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "orbis/core/Error.h"
#include "orbis/core/Log.h"
#include "orbis/inspect/Inspector.h"
#include "orbis/io/Trajectory.h"
#include "orbis/io/LocalFrame.h"
#include "orbis/io/Rawlog.h"
#include "orbis/plot/Plot.h"

namespace fs = std::filesystem;

namespace orbis::inspect {
namespace {
std::string safeName(const std::string& label) {
  std::string out;
  for (char c : label) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_') ? c : '_';
  return out;
}
cv::Scalar bgr(plot::Color c) { return cv::Scalar(c[2], c[1], c[0]); }
}  // namespace

void writeTimelinePng(const LogSummary& s, const InspectParams& params, const std::string& path) {
  const int left = 260, right = 20, top = 40, row_h = 28;
  const int width = params.timeline_width_px;
  const int rows = static_cast<int>(s.labels.size());
  const int height = top + rows * row_h + 50;
  const int pw = width - left - right;
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const double t0 = s.first_s, span = std::max(1e-9, s.duration());
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  cv::putText(img, "Sensors over time: " + fs::path(s.path).filename().string(), cv::Point(10, 25),
              font, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  for (double v : plot::niceTicks(0, span, 10)) {
    const int x = left + static_cast<int>(v / span * pw);
    cv::line(img, cv::Point(x, top), cv::Point(x, top + rows * row_h), cv::Scalar(225, 225, 225), 1);
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%g s", v);
    cv::putText(img, buf, cv::Point(x - 12, top + rows * row_h + 18), font, 0.4, cv::Scalar(60, 60, 60), 1,
                cv::LINE_AA);
  }
  for (int r = 0; r < rows; ++r) {
    const auto& l = s.labels[r];
    const int y = top + r * row_h;
    const auto color = bgr(plot::paletteColor(r));
    char name[160];
    std::snprintf(name, sizeof(name), "%s (%zu)", l.label.c_str(), l.count);
    cv::putText(img, name, cv::Point(8, y + row_h / 2 + 5), font, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    std::vector<bool> column(pw + 1, false);
    for (double t : l.times_s) {
      const int x = static_cast<int>((t - t0) / span * pw);
      if (x >= 0 && x <= pw) column[x] = true;
    }
    for (int x = 0; x <= pw; ++x)
      if (column[x]) cv::line(img, cv::Point(left + x, y + 5), cv::Point(left + x, y + row_h - 5), color, 1);
    for (const auto& g : l.gaps) {
      const int x0 = left + static_cast<int>((g.start_s - t0) / span * pw);
      const int x1 = left + static_cast<int>((g.start_s + g.length_s - t0) / span * pw);
      cv::rectangle(img, cv::Point(x0, y + 2), cv::Point(std::max(x1, x0 + 1), y + row_h - 2),
                    cv::Scalar(0, 0, 220), 1);
    }
  }
  if (!cv::imwrite(path, img)) throw core::Error(path + ": cannot write PNG");
}

void writeGpsTrackPng(const LogSummary& s, const std::string& path) {
  plot::LinePlot p(1000, 800, "GNSS tracks (local ENU at the first fix)");
  p.setLabels("east [m]", "north [m]");
  p.setEqualAspect(true);
  std::optional<io::LocalEnuFrame> frame;
  size_t k = 0;
  for (const auto& l : s.labels) {
    if (l.track.empty()) continue;
    if (!frame) frame.emplace(l.track[0].latitude_deg, l.track[0].longitude_deg, l.track[0].altitude_m);
    std::vector<double> e, n;
    for (const auto& g : l.track) {
      const auto v = frame->toEnu(g.latitude_deg, g.longitude_deg, g.altitude_m);
      e.push_back(v.x());
      n.push_back(v.y());
    }
    p.addLine(e, n, plot::paletteColor(k++), l.label, 2);
  }
  p.save(path);
}

bool writeContactSheet(const LogSummary& s, const InspectParams& params, const std::string& path) {
  size_t total = 0;
  for (const auto& l : s.labels)
    if (l.camera) total += l.count;
  if (total == 0) return false;
  const size_t wanted = std::min<size_t>(total, static_cast<size_t>(params.contact_sheet_images));
  std::vector<size_t> picks;
  for (size_t i = 0; i < wanted; ++i) picks.push_back(wanted == 1 ? 0 : i * (total - 1) / (wanted - 1));

  std::vector<cv::Mat> thumbs;
  std::vector<std::string> captions;
  io::RawlogReader reader(s.path);
  io::RawlogItem item;
  size_t image_index = 0, next_pick = 0;
  const int tw = params.thumbnail_width_px;
  try {
    while (next_pick < picks.size() && reader.next(item)) {
      if (!item.observation) continue;
      const mrpt::img::CImage* img = nullptr;
      if (auto st = std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(item.observation))
        img = &st->imageLeft;
      else if (auto im = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(item.observation))
        img = &im->image;
      if (!img) continue;
      if (image_index++ != picks[next_pick]) continue;
      while (next_pick < picks.size() && picks[next_pick] < image_index) ++next_pick;
      cv::Mat m;
      try {
        m = img->asCvMat<cv::Mat>(mrpt::img::SHALLOW_COPY).clone();
      } catch (const std::exception& e) {
        core::logWarn("contact sheet: cannot load image " + std::to_string(image_index - 1) + ": " + e.what());
        continue;
      }
      if (m.empty()) continue;
      if (m.channels() == 1) cv::cvtColor(m, m, cv::COLOR_GRAY2BGR);
      const int th = std::max(1, static_cast<int>(std::lround(static_cast<double>(m.rows) * tw / m.cols)));
      cv::Mat t;
      cv::resize(m, t, cv::Size(tw, th), 0, 0, cv::INTER_AREA);
      thumbs.push_back(t);
      char cap[128];
      std::snprintf(cap, sizeof(cap), "%s #%zu", item.observation->sensorLabel.c_str(), image_index - 1);
      captions.push_back(cap);
    }
  } catch (const io::RawlogError&) {
    // The summary already reports the error; keep the thumbnails gathered so far.
  }
  if (thumbs.empty()) return false;
  const int cols = std::min<int>(params.contact_sheet_columns, static_cast<int>(thumbs.size()));
  const int rows = static_cast<int>((thumbs.size() + cols - 1) / cols);
  int th = 0;
  for (const auto& t : thumbs) th = std::max(th, t.rows);
  const int cell_h = th + 20;
  cv::Mat sheet(rows * cell_h, cols * (tw + 4), CV_8UC3, cv::Scalar(40, 40, 40));
  for (size_t i = 0; i < thumbs.size(); ++i) {
    const int r = static_cast<int>(i) / cols, c = static_cast<int>(i) % cols;
    thumbs[i].copyTo(sheet(cv::Rect(c * (tw + 4) + 2, r * cell_h, tw, thumbs[i].rows)));
    cv::putText(sheet, captions[i], cv::Point(c * (tw + 4) + 4, r * cell_h + th + 14),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  if (!cv::imwrite(path, sheet)) throw core::Error(path + ": cannot write PNG");
  return true;
}

ExportedFiles exportAll(const LogSummary& s, const InspectParams& params, const std::string& out_dir) {
  fs::create_directories(out_dir);
  ExportedFiles files;
  const fs::path dir(out_dir);
  bool any_track = false;
  for (const auto& l : s.labels) {
    if (l.track.empty()) continue;
    any_track = true;
    const std::string base = (dir / ("gps_" + safeName(l.label))).string();
    io::writeKml(base + ".kml", l.label, l.track);
    io::writeGeoJson(base + ".geojson", l.label, l.track);
    io::writeGeoCsv(base + ".csv", l.track);
    files.paths.insert(files.paths.end(), {base + ".kml", base + ".geojson", base + ".csv"});
  }
  for (const auto& l : s.labels) {
    if (l.odometry.empty()) continue;
    io::Trajectory t;
    for (const auto& [time, x, y, yaw] : l.odometry) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      T.translation() = Eigen::Vector3d(x, y, 0);
      t.push_back({time, T});
    }
    const std::string path = (dir / ("odometry_" + safeName(l.label) + ".tum")).string();
    io::writeTum(path, t);
    files.paths.push_back(path);
  }
  const std::string timeline = (dir / "timeline.png").string();
  writeTimelinePng(s, params, timeline);
  files.paths.push_back(timeline);
  if (any_track) {
    const std::string track = (dir / "gps_track.png").string();
    writeGpsTrackPng(s, track);
    files.paths.push_back(track);
  }
  const std::string sheet = (dir / "contact_sheet.png").string();
  if (writeContactSheet(s, params, sheet)) files.paths.push_back(sheet);
  return files;
}

}  // namespace orbis::inspect
