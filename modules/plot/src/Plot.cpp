#include "orbis/plot/Plot.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "orbis/core/Error.h"

namespace orbis::plot {

Color paletteColor(size_t i) {
  static const Color kPalette[] = {kBlue, kOrange, kGreen, kRed, kPurple, kBrown, kGrey};
  return kPalette[i % 7];
}

LinePlot::LinePlot(int width_px, int height_px, std::string title)
    : width_(width_px), height_(height_px), title_(std::move(title)) {}

void LinePlot::setLabels(std::string x, std::string y) {
  x_label_ = std::move(x);
  y_label_ = std::move(y);
}

void LinePlot::addLine(const std::vector<double>& x, const std::vector<double>& y, Color c,
                       const std::string& label, int thickness) {
  series_.push_back({x, y, c, label, false, thickness});
}

void LinePlot::addPoints(const std::vector<double>& x, const std::vector<double>& y, Color c,
                         const std::string& label, int radius) {
  series_.push_back({x, y, c, label, true, radius});
}

std::vector<double> niceTicks(double lo, double hi, int count) {
  std::vector<double> ticks;
  if (!(hi > lo) || count < 1) return ticks;
  const double raw = (hi - lo) / count;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (raw <= m * mag) {
      step = m * mag;
      break;
    }
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step)
    ticks.push_back(std::abs(v) < 1e-12 * step ? 0.0 : v);
  return ticks;
}

namespace {
cv::Scalar bgr(Color c) { return cv::Scalar(c[2], c[1], c[0]); }
std::string tickText(double v, double step) {
  char buf[32];
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step)));
  std::snprintf(buf, sizeof(buf), "%.*f", std::min(decimals, 6), v);
  return buf;
}
}  // namespace

void LinePlot::save(const std::string& path) const {
  cv::Mat img(height_, width_, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 80, right = 20, top = 40, bottom = 60;
  const int pw = width_ - left - right, ph = height_ - top - bottom;
  double xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
  for (const auto& s : series_)
    for (size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      xmin = std::min(xmin, s.x[i]);
      xmax = std::max(xmax, s.x[i]);
      ymin = std::min(ymin, s.y[i]);
      ymax = std::max(ymax, s.y[i]);
    }
  if (!std::isfinite(xmin)) xmin = 0, xmax = 1, ymin = 0, ymax = 1;
  if (xmax - xmin < 1e-9) xmin -= 0.5, xmax += 0.5;
  if (ymax - ymin < 1e-9) ymin -= 0.5, ymax += 0.5;
  const double padx = 0.05 * (xmax - xmin), pady = 0.05 * (ymax - ymin);
  xmin -= padx, xmax += padx, ymin -= pady, ymax += pady;
  if (equal_aspect_) {
    const double sx = (xmax - xmin) / pw, sy = (ymax - ymin) / ph;
    const double s = std::max(sx, sy);
    const double cx = 0.5 * (xmin + xmax), cy = 0.5 * (ymin + ymax);
    xmin = cx - 0.5 * s * pw, xmax = cx + 0.5 * s * pw;
    ymin = cy - 0.5 * s * ph, ymax = cy + 0.5 * s * ph;
  }
  auto px = [&](double x, double y) {
    return cv::Point(left + static_cast<int>(std::lround((x - xmin) / (xmax - xmin) * pw)),
                     top + ph - static_cast<int>(std::lround((y - ymin) / (ymax - ymin) * ph)));
  };
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  // Grid and ticks.
  const auto xt = niceTicks(xmin, xmax, 8), yt = niceTicks(ymin, ymax, 6);
  const double xs = xt.size() > 1 ? xt[1] - xt[0] : 1, ys = yt.size() > 1 ? yt[1] - yt[0] : 1;
  for (double v : xt) {
    const cv::Point p = px(v, ymin);
    cv::line(img, cv::Point(p.x, top), cv::Point(p.x, top + ph), cv::Scalar(230, 230, 230), 1);
    cv::putText(img, tickText(v, xs), cv::Point(p.x - 20, top + ph + 20), font, 0.4,
                cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  for (double v : yt) {
    const cv::Point p = px(xmin, v);
    cv::line(img, cv::Point(left, p.y), cv::Point(left + pw, p.y), cv::Scalar(230, 230, 230), 1);
    cv::putText(img, tickText(v, ys), cv::Point(5, p.y + 4), font, 0.4, cv::Scalar(60, 60, 60), 1,
                cv::LINE_AA);
  }
  cv::rectangle(img, cv::Rect(left, top, pw, ph), cv::Scalar(0, 0, 0), 1);
  cv::putText(img, title_, cv::Point(left, 25), font, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, x_label_, cv::Point(left + pw / 2 - 40, height_ - 15), font, 0.5,
              cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, y_label_, cv::Point(5, top - 8), font, 0.45, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  // Data, clipped to the plot area.
  cv::Mat area = img(cv::Rect(left, top, pw, ph));
  const cv::Point offset(left, top);
  for (const auto& s : series_) {
    std::vector<cv::Point> pts;
    for (size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        if (!s.points && pts.size() > 1)
          cv::polylines(area, pts, false, bgr(s.color), s.size, cv::LINE_AA);
        pts.clear();
        continue;
      }
      pts.push_back(px(s.x[i], s.y[i]) - offset);
    }
    if (s.points)
      for (const auto& p : pts) cv::circle(area, p, s.size, bgr(s.color), cv::FILLED, cv::LINE_AA);
    else if (pts.size() > 1)
      cv::polylines(area, pts, false, bgr(s.color), s.size, cv::LINE_AA);
  }
  // Legend.
  int ly = top + 18;
  for (const auto& s : series_) {
    if (s.label.empty()) continue;
    cv::line(img, cv::Point(left + pw - 170, ly - 4), cv::Point(left + pw - 145, ly - 4),
             bgr(s.color), 3);
    cv::putText(img, s.label, cv::Point(left + pw - 140, ly), font, 0.45, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
    ly += 18;
  }
  if (!cv::imwrite(path, img)) throw core::Error(path + ": cannot write PNG");
}

}  // namespace orbis::plot
