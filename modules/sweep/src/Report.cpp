#include "orbis/sweep/Report.h"

#include "Text.h"

#include <algorithm>
#include <array>
#include <optional>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "orbis/core/Binary.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace orbis::sweep {
namespace {


std::string esc(const std::string& s) { return core::xmlEscape(s); }

std::string num(double v, int prec = 4) {
  if (!std::isfinite(v)) return "–";
  std::ostringstream os;
  os << std::setprecision(prec) << v;
  return os.str();
}

const char* kColors[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                         "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
const char* color(size_t i) { return kColors[i % 10]; }

/** Viridis-like ramp for t in [0, 1]. */
std::string ramp(double t) {
  t = std::clamp(t, 0.0, 1.0);
  static const double c[5][3] = {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}};
  const double x = t * 4;
  const int i = std::min(3, static_cast<int>(x));
  const double f = x - i;
  char buf[16];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", static_cast<int>(c[i][0] + f * (c[i + 1][0] - c[i][0])),
                static_cast<int>(c[i][1] + f * (c[i + 1][1] - c[i][1])), static_cast<int>(c[i][2] + f * (c[i + 1][2] - c[i][2])));
  return buf;
}

/** One SVG plot: data coordinates mapped into a fixed frame with ticks and labels. */
class Plot {
 public:
  Plot(std::string title, std::string xlabel, std::string ylabel, int w = 520, int h = 330)
      : title_(std::move(title)), xl_(std::move(xlabel)), yl_(std::move(ylabel)), w_(w), h_(h) {}
  void extend(double x, double y) {
    if (!std::isfinite(x) || !std::isfinite(y)) return;
    x0_ = std::min(x0_, x), x1_ = std::max(x1_, x), y0_ = std::min(y0_, y), y1_ = std::max(y1_, y);
  }
  void equalAspect() { equal_ = true; }
  void category(std::vector<std::string> names) {
    cats_ = std::move(names);
    mb_ = 130, ml_ = 150;  // room for the slanted names
  }
  /** Fixes the ranges (after every extend); call before drawing. */
  void frame() {
    if (!(x0_ <= x1_)) x0_ = 0, x1_ = 1;
    if (!(y0_ <= y1_)) y0_ = 0, y1_ = 1;
    if (x1_ - x0_ < 1e-12) x0_ -= 0.5, x1_ += 0.5;
    if (y1_ - y0_ < 1e-12) y0_ -= 0.5, y1_ += 0.5;
    const double px = 0.05 * (x1_ - x0_), py = 0.07 * (y1_ - y0_);
    x0_ -= px, x1_ += px, y0_ -= py, y1_ += py;
    if (equal_) {
      const double sx = (x1_ - x0_) / pw(), sy = (y1_ - y0_) / ph();
      if (sx > sy) {
        const double c = 0.5 * (y0_ + y1_), half = 0.5 * sx * ph();
        y0_ = c - half, y1_ = c + half;
      } else {
        const double c = 0.5 * (x0_ + x1_), half = 0.5 * sy * pw();
        x0_ = c - half, x1_ = c + half;
      }
    }
  }
  double X(double x) const { return ml_ + (x - x0_) / (x1_ - x0_) * pw(); }
  double Y(double y) const { return mt_ + (1 - (y - y0_) / (y1_ - y0_)) * ph(); }
  void polyline(const std::vector<std::pair<double, double>>& pts, const std::string& col, double width = 1.5,
                const std::string& dash = "") {
    if (pts.empty()) return;
    body_ << "<polyline class=\"data\" fill=\"none\" stroke=\"" << col << "\" stroke-width=\"" << width << "\"";
    if (!dash.empty()) body_ << " stroke-dasharray=\"" << dash << "\"";
    body_ << " points=\"";
    for (const auto& [x, y] : pts)
      if (std::isfinite(x) && std::isfinite(y)) body_ << num(X(x), 6) << "," << num(Y(y), 6) << " ";
    body_ << "\"/>\n";
  }
  void segment(double xa, double ya, double xb, double yb, const std::string& col, double width) {
    body_ << "<line class=\"data\" x1=\"" << num(X(xa), 6) << "\" y1=\"" << num(Y(ya), 6) << "\" x2=\"" << num(X(xb), 6)
          << "\" y2=\"" << num(Y(yb), 6) << "\" stroke=\"" << col << "\" stroke-width=\"" << width << "\"/>\n";
  }
  void dot(double x, double y, const std::string& col, double r = 3, const std::string& tip = "") {
    if (!std::isfinite(x) || !std::isfinite(y)) return;
    body_ << "<circle class=\"data\" cx=\"" << num(X(x), 6) << "\" cy=\"" << num(Y(y), 6) << "\" r=\"" << r << "\" fill=\"" << col << "\">";
    if (!tip.empty()) body_ << "<title>" << esc(tip) << "</title>";
    body_ << "</circle>\n";
  }
  void rect(double xa, double ya, double xb, double yb, const std::string& col) {
    const double l = std::min(X(xa), X(xb)), r = std::max(X(xa), X(xb)), t = std::min(Y(ya), Y(yb)), b = std::max(Y(ya), Y(yb));
    body_ << "<rect class=\"data\" x=\"" << num(l, 6) << "\" y=\"" << num(t, 6) << "\" width=\"" << num(std::max(1.0, r - l), 6)
          << "\" height=\"" << num(std::max(1.0, b - t), 6) << "\" fill=\"" << col << "\" fill-opacity=\"0.35\" stroke=\"" << col << "\"/>\n";
  }
  void legend(const std::vector<std::pair<std::string, std::string>>& items) { legend_ = items; }
  void colorbar(double lo, double hi, const std::string& label) { bar_ = true, bar_lo_ = lo, bar_hi_ = hi, bar_label_ = label; }
  std::string svg() const {
    std::ostringstream s;
    s << "<svg class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w_ << "\" height=\"" << h_ << "\" viewBox=\"0 0 "
      << w_ << " " << h_ << "\">\n<rect x=\"0\" y=\"0\" width=\"" << w_ << "\" height=\"" << h_ << "\" fill=\"#fff\"/>\n";
    s << "<text x=\"" << w_ / 2 << "\" y=\"16\" text-anchor=\"middle\" font-size=\"13\" font-weight=\"bold\">" << esc(title_) << "</text>\n";
    s << "<rect x=\"" << ml_ << "\" y=\"" << mt_ << "\" width=\"" << pw() << "\" height=\"" << ph()
      << "\" fill=\"none\" stroke=\"#999\"/>\n";
    for (double v : ticks(x0_, x1_)) {
      if (!cats_.empty()) break;
      s << "<line x1=\"" << num(X(v), 6) << "\" y1=\"" << mt_ + ph() << "\" x2=\"" << num(X(v), 6) << "\" y2=\"" << mt_
        << "\" stroke=\"#eee\"/><text x=\"" << num(X(v), 6) << "\" y=\"" << mt_ + ph() + 14
        << "\" text-anchor=\"middle\" font-size=\"10\">" << num(v) << "</text>\n";
    }
    for (size_t i = 0; i < cats_.size(); ++i) {
      const double x = X(static_cast<double>(i)), y = mt_ + ph() + 10;
      s << "<text transform=\"translate(" << num(x, 6) << "," << num(y, 6) << ") rotate(-30)\" text-anchor=\"end\" font-size=\"9\">"
        << esc(cats_[i].size() > 40 ? cats_[i].substr(0, 38) + "…" : cats_[i]) << "<title>" << esc(cats_[i]) << "</title></text>\n";
    }
    for (double v : ticks(y0_, y1_))
      s << "<line x1=\"" << ml_ << "\" y1=\"" << num(Y(v), 6) << "\" x2=\"" << ml_ + pw() << "\" y2=\"" << num(Y(v), 6)
        << "\" stroke=\"#eee\"/><text x=\"" << ml_ - 4 << "\" y=\"" << num(Y(v) + 3, 6)
        << "\" text-anchor=\"end\" font-size=\"10\">" << num(v) << "</text>\n";
    s << "<text x=\"" << ml_ + pw() / 2 << "\" y=\"" << h_ - 6 << "\" text-anchor=\"middle\" font-size=\"11\">" << esc(xl_) << "</text>\n";
    s << "<text transform=\"translate(12," << mt_ + ph() / 2 << ") rotate(-90)\" text-anchor=\"middle\" font-size=\"11\">" << esc(yl_)
      << "</text>\n";
    s << body_.str();
    for (size_t i = 0; i < legend_.size(); ++i)
      s << "<rect x=\"" << ml_ + 8 << "\" y=\"" << mt_ + 6 + 14 * i << "\" width=\"10\" height=\"10\" fill=\"" << legend_[i].second
        << "\"/><text x=\"" << ml_ + 22 << "\" y=\"" << mt_ + 15 + 14 * i << "\" font-size=\"10\">" << esc(legend_[i].first)
        << "</text>\n";
    if (bar_) {
      const int bx = w_ - mr_ + 8, by = mt_, bh = ph();
      for (int k = 0; k < 20; ++k)
        s << "<rect x=\"" << bx << "\" y=\"" << by + bh * (19 - k) / 20.0 << "\" width=\"12\" height=\"" << bh / 20.0 + 0.5
          << "\" fill=\"" << ramp(k / 19.0) << "\"/>\n";
      s << "<text x=\"" << bx + 14 << "\" y=\"" << by + 8 << "\" font-size=\"9\">" << num(bar_hi_, 3) << "</text><text x=\"" << bx + 14
        << "\" y=\"" << by + bh << "\" font-size=\"9\">" << num(bar_lo_, 3) << "</text><text x=\"" << bx << "\" y=\"" << by - 4
        << "\" font-size=\"9\">" << esc(bar_label_) << "</text>\n";
    }
    s << "</svg>\n";
    return s.str();
  }

 private:
  int pw() const { return w_ - ml_ - mr_; }
  int ph() const { return h_ - mt_ - mb_; }
  static std::vector<double> ticks(double lo, double hi) {
    std::vector<double> t;
    const double range = hi - lo;
    if (!(range > 0) || !std::isfinite(range)) return t;
    const double raw = range / 5, mag = std::pow(10, std::floor(std::log10(raw)));
    const double step = raw / mag < 1.5 ? mag : raw / mag < 3.5 ? 2 * mag : raw / mag < 7.5 ? 5 * mag : 10 * mag;
    for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * range; v += step) t.push_back(std::abs(v) < 1e-12 * step ? 0 : v);
    return t;
  }
  std::string title_, xl_, yl_;
  int w_, h_, ml_ = 58, mr_ = 52, mt_ = 26, mb_ = 40;
  double x0_ = 1e300, x1_ = -1e300, y0_ = 1e300, y1_ = -1e300;
  bool equal_ = false, bar_ = false;
  double bar_lo_ = 0, bar_hi_ = 1;
  std::string bar_label_;
  std::vector<std::string> cats_;
  std::vector<std::pair<std::string, std::string>> legend_;
  std::ostringstream body_;
};

/** The two axes along which `pts` spread most (a top view of a car or a UAV path in any frame). */
std::pair<int, int> mainAxes(const std::vector<std::array<double, 3>>& pts) {
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (const auto& p : pts)
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], p[k]), hi[k] = std::max(hi[k], p[k]);
  int a[3] = {0, 1, 2};
  std::sort(a, a + 3, [&](int i, int j) { return hi[i] - lo[i] > hi[j] - lo[j]; });
  return {std::min(a[0], a[1]), std::max(a[0], a[1])};
}
const char* axisName(int k) { return k == 0 ? "x [m]" : k == 1 ? "y [m]" : "z [m]"; }

std::vector<std::array<double, 3>> points(const json& arr) {
  std::vector<std::array<double, 3>> out;
  for (const auto& p : arr)
    if (p.is_array() && p.size() == 3) out.push_back({p[0].get<double>(), p[1].get<double>(), p[2].get<double>()});
  return out;
}

std::optional<double> number(const json& row, const std::string& key) {
  if (!row.contains(key)) return std::nullopt;
  const auto& v = row[key];
  if (v.is_number()) return v.get<double>();
  if (v.is_string()) return core::parseDouble(v.get<std::string>());
  return std::nullopt;
}

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  return i + 1 < v.size() ? v[i] + (pos - i) * (v[i + 1] - v[i]) : v[i];
}

const char* kPageHead = R"(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>%TITLE%</title>
<style>
body{font-family:sans-serif;margin:20px;color:#222;max-width:1700px}
h1{font-size:22px}h2{font-size:17px;margin-top:28px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:12px}th,td{border:1px solid #ddd;padding:3px 6px;text-align:right;white-space:nowrap}
th{background:#f3f3f3;cursor:pointer;position:sticky;top:0}td.t{text-align:left}
tr.failed td{background:#fde8e8}tr.pending td{background:#f6f6f6;color:#888}
.plots{display:flex;flex-wrap:wrap;gap:10px}.note{color:#666;font-size:12px}
pre{background:#f7f7f7;padding:8px;font-size:11px;overflow:auto;max-height:400px}
.tablewrap{max-height:520px;overflow:auto;border:1px solid #ddd}
</style></head><body>
)";

const char* kPageScript = R"(<script>
(function(){
  var t0 = performance.now();
  document.querySelectorAll('table.sortable').forEach(function(table){
    var heads = table.querySelectorAll('th');
    heads.forEach(function(th, col){
      th.addEventListener('click', function(){
        var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
        var asc = th.getAttribute('data-dir') !== 'asc';
        heads.forEach(function(h){ h.removeAttribute('data-dir'); });
        th.setAttribute('data-dir', asc ? 'asc' : 'desc');
        rows.sort(function(a, b){
          var x = a.cells[col].getAttribute('data-v') || a.cells[col].textContent;
          var y = b.cells[col].getAttribute('data-v') || b.cells[col].textContent;
          var nx = parseFloat(x), ny = parseFloat(y), r;
          if (!isNaN(nx) && !isNaN(ny)) r = nx - ny; else r = x < y ? -1 : x > y ? 1 : 0;
          return asc ? r : -r;
        });
        rows.forEach(function(r){ body.appendChild(r); });
      });
    });
  });
  function check(){
    var plots = document.querySelectorAll('svg.plot'), empty = [];
    plots.forEach(function(p, i){ if (p.querySelectorAll('.data').length === 0) empty.push(i); });
    var ms = Math.round(performance.now());
    if (empty.length) { console.error('report: empty plots ' + empty.join(',')); document.body.setAttribute('data-check', 'empty plots=' + plots.length + ' empty=' + empty.join(',') + ' load_ms=' + ms); }
    else document.body.setAttribute('data-check', 'ok plots=' + plots.length + ' load_ms=' + ms + ' script_ms=' + Math.round(performance.now() - t0));
  }
  if (document.readyState === 'complete') check(); else window.addEventListener('load', check);
})();
</script>
)";

std::string page(const std::string& title, const std::string& body) {
  std::string head = kPageHead;
  head.replace(head.find("%TITLE%"), 7, esc(title));
  return head + body + kPageScript + "</body></html>\n";
}

std::string imageDataUri(const fs::path& p) {
  const cv::Mat img = cv::imread(p.string(), cv::IMREAD_UNCHANGED);
  if (img.empty()) return "";
  cv::Mat small = img;
  if (img.cols > 900) cv::resize(img, small, cv::Size(900, img.rows * 900 / img.cols), 0, 0, cv::INTER_AREA);
  std::vector<uchar> png;
  cv::imencode(".png", small, png);
  static const char* b64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out = "data:image/png;base64,";
  for (size_t i = 0; i < png.size(); i += 3) {
    const unsigned v = (png[i] << 16) | ((i + 1 < png.size() ? png[i + 1] : 0) << 8) | (i + 2 < png.size() ? png[i + 2] : 0);
    out += b64[(v >> 18) & 63];
    out += b64[(v >> 12) & 63];
    out += i + 1 < png.size() ? b64[(v >> 6) & 63] : '=';
    out += i + 2 < png.size() ? b64[v & 63] : '=';
  }
  return out;
}

// ---------------------------------------------------------------- sweep report

const std::vector<std::string> kDefaultMetrics{"eval.ape.translation_m.rmse", "eval.start_pose_drift_percent",
                                               "summary.losses", "summary.lost_frames", "summary.ms_per_frame.median"};

struct PaperRow {
  const char* label;
  const char* key;
};
const PaperRow kPaperRows[] = {
    {"losses", "summary.gps_slam_metrics.times_lost"},
    {"lost frames", "summary.gps_slam_metrics.lost_frames"},
    {"calls to TrackReferenceKeyFrame", "summary.gps_slam_metrics.track_reference_keyframe_calls"},
    {"erroneous frames (> 1 m)", "eval.erroneous_frames_1m"},
    {"false map points [%]", "eval.false_map_points.percent"},
    {"map points", "summary.gps_slam_metrics.map_points"},
    {"tracking time mean [ms]", "summary.gps_slam_metrics.tracking_ms.mean"},
    {"relocalisation time mean [ms]", "summary.gps_slam_metrics.relocalisation_ms_mean"},
    {"ATE RMSE [m]", "eval.ape.translation_m.rmse"},
    {"drift from the start pose [%]", "eval.start_pose_drift_percent"},
};

std::string groupKey(const json& row) {
  return row.value("log", std::string()) + " / " + row.value("config", std::string()) +
         (row.value("overrides", std::string()).empty() ? "" : " / " + row.value("overrides", std::string()));
}

std::string sweepReport(const fs::path& dir) {
  const json rows = json::parse(readText(dir / "results.json"));
  json prov = json::object();
  if (fs::exists(dir / "sweep.json")) prov = json::parse(readText(dir / "sweep.json"));
  const std::string name = prov.value("sweep", dir.filename().string());
  // The sweep's headline metrics ([sweep] metrics, kept in sweep.json), else the defaults present.
  std::vector<std::string> metrics;
  const std::string text = prov.value("sweep_text", std::string());
  if (prov.contains("metrics") && prov["metrics"].is_array())
    for (const auto& m : prov["metrics"])
      if (m.is_string()) metrics.push_back(m.get<std::string>());
  if (metrics.empty()) metrics = kDefaultMetrics;
  metrics.erase(std::remove_if(metrics.begin(), metrics.end(),
                               [&](const std::string& m) {
                                 return std::none_of(rows.begin(), rows.end(), [&](const json& r) { return number(r, m).has_value(); });
                               }),
                metrics.end());

  std::map<std::string, int> status;
  for (const auto& r : rows) ++status[r.value("status", std::string())];
  std::ostringstream b;
  b << "<h1>Sweep " << esc(name) << "</h1>\n<p>" << rows.size() << " jobs:";
  for (const auto& [s, n] : status) b << " " << n << " " << esc(s) << ";";
  b << " folder <code>" << esc(fs::absolute(dir).string()) << "</code></p>\n";

  // Results table.
  b << "<h2>Results</h2><p class=\"note\">Click a column to sort. Every metric of every job is in results.csv / "
       "results.json.</p><div class=\"tablewrap\"><table class=\"sortable\" id=\"results\"><thead><tr>";
  const std::vector<std::string> fixed{"job", "log", "config", "overrides", "repeat", "status", "wall_s", "peak_rss_mb"};
  for (const auto& c : fixed) b << "<th>" << esc(c) << "</th>";
  for (const auto& m : metrics) b << "<th>" << esc(m) << "</th>";
  b << "<th>error</th></tr></thead><tbody>\n";
  for (const auto& r : rows) {
    const std::string st = r.value("status", std::string());
    b << "<tr class=\"" << (st == "ok" ? "ok" : st == "pending" ? "pending" : "failed") << "\">";
    for (const auto& c : fixed) {
      const auto n = (c == "wall_s" || c == "peak_rss_mb" || c == "repeat") ? number(r, c) : std::nullopt;
      if (n)
        b << "<td data-v=\"" << *n << "\">" << num(*n) << "</td>";
      else
        b << "<td class=\"t\">" << esc(r.contains(c) && r[c].is_string() ? r[c].get<std::string>() : "") << "</td>";
    }
    for (const auto& m : metrics) {
      const auto n = number(r, m);
      b << "<td data-v=\"" << (n ? num(*n, 12) : "") << "\">" << (n ? num(*n) : "") << "</td>";
    }
    b << "<td class=\"t\">" << esc(r.value("error", std::string()).substr(0, 160)) << "</td></tr>\n";
  }
  b << "</tbody></table></div>\n";

  // Metric vs parameter: every grid key whose values are numbers.
  std::map<std::string, std::set<std::string>> param_values;
  for (const auto& r : rows)
    for (const auto& kv : core::split(r.value("overrides", std::string()), ";")) {
      const auto eq = kv.find('=');
      if (eq != std::string::npos) param_values[kv.substr(0, eq)].insert(kv.substr(eq + 1));
    }
  std::vector<std::string> params;
  for (const auto& [k, vals] : param_values)
    if (vals.size() >= 2 && std::all_of(vals.begin(), vals.end(), [](const std::string& v) { return core::parseDouble(v).has_value(); }))
      params.push_back(k);
  auto paramOf = [](const json& r, const std::string& key) -> std::optional<double> {
    for (const auto& kv : core::split(r.value("overrides", std::string()), ";"))
      if (core::startsWith(kv, key + "=")) return core::parseDouble(kv.substr(key.size() + 1));
    return std::nullopt;
  };
  if (!params.empty()) {
    b << "<h2>Metrics against parameters</h2><p class=\"note\">Median over repeats (dots: each repeat), one line per log "
         "and config with the other parameters fixed.</p><div class=\"plots\">\n";
    for (const auto& p : params)
      for (const auto& m : metrics) {
        Plot plot(m + " vs " + p, p, m);
        // Series: rows that agree on everything but p.
        std::map<std::string, std::map<double, std::vector<double>>> series;
        for (const auto& r : rows) {
          const auto x = paramOf(r, p);
          const auto y = number(r, m);
          if (!x || !y || r.value("status", std::string()) != "ok") continue;
          std::string rest;
          for (const auto& kv : core::split(r.value("overrides", std::string()), ";"))
            if (!core::startsWith(kv, p + "=")) rest += ";" + kv;
          series[r.value("log", std::string()) + "/" + r.value("config", std::string()) + rest][*x].push_back(*y);
          plot.extend(*x, *y);
        }
        plot.frame();
        std::vector<std::pair<std::string, std::string>> legend;
        size_t i = 0;
        for (const auto& [sname, pts] : series) {
          std::vector<std::pair<double, double>> line;
          for (const auto& [x, ys] : pts) {
            line.emplace_back(x, median(ys));
            for (double y : ys) plot.dot(x, y, color(i), 2.5, sname + ": " + num(y));
          }
          plot.polyline(line, color(i));
          if (legend.size() < 8) legend.emplace_back(sname, color(i));
          ++i;
        }
        plot.legend(legend);
        b << plot.svg();
      }
    b << "</div>\n";
  }

  // Box plots over repeats.
  std::map<std::string, std::vector<const json*>> groups;
  for (const auto& r : rows)
    if (r.value("status", std::string()) == "ok") groups[groupKey(r)].push_back(&r);
  const bool repeats = std::any_of(groups.begin(), groups.end(), [](const auto& g) { return g.second.size() >= 2; });
  if (repeats) {
    b << "<h2>Spread over repeats</h2><p class=\"note\">Box: quartiles, line: median, whiskers: min and max.</p><div class=\"plots\">\n";
    for (const auto& m : metrics) {
      std::vector<std::string> names;
      std::vector<std::vector<double>> values;
      for (const auto& [g, rs] : groups) {
        std::vector<double> v;
        for (const auto* r : rs)
          if (auto n = number(*r, m)) v.push_back(*n);
        if (v.size() < 2) continue;
        names.push_back(g);
        values.push_back(v);
      }
      if (names.empty()) continue;
      Plot plot(m + " over repeats", "", m, std::max(420, 60 * static_cast<int>(names.size()) + 220), 430);
      plot.category(names);
      plot.extend(-0.5, values[0][0]);
      plot.extend(names.size() - 0.5, values[0][0]);
      for (const auto& v : values)
        for (double y : v) plot.extend(0, y);
      plot.frame();
      for (size_t i = 0; i < names.size(); ++i) {
        const double x = static_cast<double>(i);
        const auto& v = values[i];
        const double lo = *std::min_element(v.begin(), v.end()), hi = *std::max_element(v.begin(), v.end());
        plot.segment(x, lo, x, hi, color(i), 1);
        plot.rect(x - 0.25, quantile(v, 0.25), x + 0.25, quantile(v, 0.75), color(i));
        plot.segment(x - 0.25, median(v), x + 0.25, median(v), "#000", 2);
      }
      b << plot.svg();
    }
    b << "</div>\n";
  }

  // Trajectories against ground truth, and the error on the path.
  std::map<std::string, std::vector<std::pair<std::string, json>>> tracks;  // log -> (group, track)
  for (const auto& r : rows) {
    if (r.value("status", std::string()) != "ok" || r.value("repeat", 0) != 0) continue;
    const fs::path t = dir / "jobs" / r.value("job", std::string()) / "track.json";
    if (!fs::is_regular_file(t)) continue;
    try {
      tracks[r.value("log", std::string())].emplace_back(groupKey(r), json::parse(readText(t)));
    } catch (const std::exception&) {
    }
  }
  if (!tracks.empty()) {
    b << "<h2>Trajectories against ground truth</h2><p class=\"note\">Each estimate aligned to the ground truth as "
         "<code>orbis eval</code> aligns it (first repeat of each config), seen along the two axes the ground truth spans most.</p>"
         "<div class=\"plots\">\n";
    for (const auto& [log, list] : tracks) {
      const auto gt = points(list.front().second["gt"]);
      const auto [a, c] = mainAxes(gt);
      Plot plot("log " + log, axisName(a), axisName(c), 560, 420);
      plot.equalAspect();
      for (const auto& [g, t] : list) {
        for (const auto& p : points(t["gt"])) plot.extend(p[a], p[c]);
        for (const auto& p : points(t["est"])) plot.extend(p[a], p[c]);
      }
      plot.frame();
      std::vector<std::pair<double, double>> line;
      for (const auto& p : gt) line.emplace_back(p[a], p[c]);
      plot.polyline(line, "#000", 2.5, "6,3");
      std::vector<std::pair<std::string, std::string>> legend{{"ground truth", "#000"}};
      for (size_t i = 0; i < list.size() && i < 10; ++i) {
        std::vector<std::pair<double, double>> e;
        for (const auto& p : points(list[i].second["est"])) e.emplace_back(p[a], p[c]);
        plot.polyline(e, color(i));
        if (legend.size() < 9) legend.emplace_back(list[i].first, color(i));
      }
      plot.legend(legend);
      b << plot.svg();
    }
    b << "</div>\n<h2>Position error on the path</h2><p class=\"note\">Colour: the aligned position error of each frame.</p>"
         "<div class=\"plots\">\n";
    size_t shown = 0;
    for (const auto& [log, list] : tracks)
      for (const auto& [g, t] : list) {
        if (++shown > 24) break;
        const auto est = points(t["est"]);
        std::vector<double> err;
        for (const auto& e : t["err"]) err.push_back(e.get<double>());
        if (est.size() < 2 || err.size() != est.size()) continue;
        const auto [a, c] = mainAxes(points(t["gt"]));
        Plot plot(g, axisName(a), axisName(c), 420, 340);
        plot.equalAspect();
        for (const auto& p : est) plot.extend(p[a], p[c]);
        plot.frame();
        const double hi = std::max(1e-6, *std::max_element(err.begin(), err.end()));
        for (size_t i = 1; i < est.size(); ++i)
          plot.segment(est[i - 1][a], est[i - 1][c], est[i][a], est[i][c], ramp(err[i] / hi), 3);
        plot.colorbar(0, hi, "error [m]");
        b << plot.svg();
      }
    b << "</div>\n";
  }

  // The GPS-SLAM paper's table for A/B pairs.
  std::vector<std::pair<std::string, std::string>> pairs;
  if (prov.contains("ab_pairs") && prov["ab_pairs"].is_array())
    for (const auto& p : prov["ab_pairs"])
      if (p.is_array() && p.size() == 2 && p[0].is_string() && p[1].is_string()) pairs.emplace_back(p[0], p[1]);
  if (!pairs.empty()) {
    b << "<h2>A/B: the GPS-SLAM paper's metrics</h2><p class=\"note\">Mean over the repeats and grid points of each "
         "config; change = (B - A) / A.</p>\n";
    for (const auto& [A, B] : pairs) {
      std::set<std::string> logs;  // the logs both configs ran on
      for (const auto& r : rows)
        if (r.value("config", std::string()) == A &&
            std::any_of(rows.begin(), rows.end(), [&](const json& x) {
              return x.value("config", std::string()) == B && x.value("log", std::string()) == r.value("log", std::string());
            }))
          logs.insert(r.value("log", std::string()));
      b << "<h3>" << esc(A) << " → " << esc(B) << "</h3><table><thead><tr><th>metric</th>";
      for (const auto& l : logs) b << "<th>" << esc(l) << ": " << esc(A) << "</th><th>" << esc(B) << "</th><th>change</th>";
      b << "</tr></thead><tbody>\n";
      for (const auto& pr : kPaperRows) {
        b << "<tr><td class=\"t\">" << pr.label << "</td>";
        for (const auto& l : logs) {
          auto mean = [&](const std::string& cfg) {
            double s = 0;
            int n = 0;
            for (const auto& r : rows)
              if (r.value("log", std::string()) == l && r.value("config", std::string()) == cfg &&
                  r.value("status", std::string()) == "ok")
                if (auto v = number(r, pr.key)) s += *v, ++n;
            return n ? s / n : NAN;
          };
          const double a = mean(A), bb = mean(B);
          b << "<td>" << num(a) << "</td><td>" << num(bb) << "</td><td>"
            << (std::isfinite(a) && std::isfinite(bb) && std::abs(a) > 1e-12 ? num(100 * (bb - a) / a, 3) + " %" : "–") << "</td>";
        }
        b << "</tr>\n";
      }
      b << "</tbody></table>\n";
    }
  }

  // Provenance.
  b << "<h2>Provenance</h2><table><tbody>";
  for (const char* k : {"orbis", "orbis_program", "machine", "engine", "workers", "sweep_file"})
    if (prov.contains(k)) b << "<tr><td class=\"t\">" << k << "</td><td class=\"t\">" << esc(prov[k].is_string() ? prov[k].get<std::string>() : prov[k].dump()) << "</td></tr>";
  b << "</tbody></table>\n<details><summary>sweep INI</summary><pre>" << esc(text) << "</pre></details>\n";
  std::set<std::string> configs_shown;
  for (const auto& r : rows) {
    const std::string cfg = r.value("config", std::string());
    const fs::path eff = dir / "jobs" / r.value("job", std::string()) / "run" / "config_effective.ini";
    if (configs_shown.count(cfg) || !fs::is_regular_file(eff)) continue;
    configs_shown.insert(cfg);
    b << "<details><summary>effective config of " << esc(cfg) << " (job " << esc(r.value("job", std::string())) << ")</summary><pre>"
      << esc(readText(eff)) << "</pre></details>\n";
  }
  return page("Orbis sweep " + name, b.str());
}

// ---------------------------------------------------------------- run report

std::string runReport(const fs::path& dir) {
  const json summary = json::parse(readText(dir / "summary.json"));
  std::ostringstream b;
  b << "<h1>Orbis run " << esc(fs::absolute(dir).filename().string()) << "</h1>\n";
  b << "<h2>Summary</h2><table><tbody>\n";
  const std::pair<const char*, const char*> facts[] = {
      {"mode", "mode"}, {"frames", "frames"}, {"keyframes", "keyframes_inserted"}, {"map points", "map_points"},
      {"losses", "losses"}, {"lost frames", "lost_frames"}, {"frames per second", "frames_per_second"}, {"error", "error"}};
  for (const auto& [label, key] : facts)
    if (summary.contains(key) && !summary[key].is_null())
      b << "<tr><td class=\"t\">" << label << "</td><td class=\"t\">"
        << esc(summary[key].is_string() ? summary[key].get<std::string>() : summary[key].dump()) << "</td></tr>\n";
  if (summary.contains("ms_per_frame"))
    b << "<tr><td class=\"t\">ms per frame (median, p95)</td><td class=\"t\">" << num(summary["ms_per_frame"].value("median", NAN)) << ", "
      << num(summary["ms_per_frame"].value("p95", NAN)) << "</td></tr>\n";
  b << "</tbody></table>\n<div class=\"plots\">\n";

  // Trajectory (and, for a sweep job, the aligned estimate against ground truth).
  if (fs::is_regular_file(dir / "trajectory_tum.txt")) {
    const auto traj = io::readTum((dir / "trajectory_tum.txt").string());
    std::vector<std::array<double, 3>> pts;
    for (const auto& p : traj) pts.push_back({p.pose.translation().x(), p.pose.translation().y(), p.pose.translation().z()});
    if (!pts.empty()) {
      const auto [a, c] = mainAxes(pts);
      Plot plot("trajectory (camera frame of the first pose)", axisName(a), axisName(c), 520, 420);
      plot.equalAspect();
      for (const auto& p : pts) plot.extend(p[a], p[c]);
      plot.frame();
      std::vector<std::pair<double, double>> line;
      for (const auto& p : pts) line.emplace_back(p[a], p[c]);
      plot.polyline(line, color(0), 2);
      plot.dot(line.front().first, line.front().second, "#2ca02c", 4, "start");
      b << plot.svg();
    }
  }
  const fs::path track = dir.parent_path() / "track.json";
  if (fs::is_regular_file(track)) {
    const json t = json::parse(readText(track));
    const auto gt = points(t["gt"]), est = points(t["est"]);
    if (!gt.empty()) {
      const auto [a, c] = mainAxes(gt);
      Plot plot("aligned estimate against ground truth", axisName(a), axisName(c), 520, 420);
      plot.equalAspect();
      for (const auto& p : gt) plot.extend(p[a], p[c]);
      for (const auto& p : est) plot.extend(p[a], p[c]);
      plot.frame();
      std::vector<std::pair<double, double>> g, e;
      for (const auto& p : gt) g.emplace_back(p[a], p[c]);
      for (const auto& p : est) e.emplace_back(p[a], p[c]);
      plot.polyline(g, "#000", 2.5, "6,3");
      plot.polyline(e, color(0), 1.5);
      plot.legend({{"ground truth", "#000"}, {"estimate", color(0)}});
      b << plot.svg();
    }
  }
  // The geo track.
  if (fs::is_regular_file(dir / "trajectory_geo.csv")) {
    std::vector<std::pair<double, double>> ll;
    std::ifstream in(dir / "trajectory_geo.csv");
    int lat_col = -1, lon_col = -1;
    for (std::string line; std::getline(in, line);) {
      const auto f = core::split(line, ",");
      if (lat_col < 0) {
        for (size_t i = 0; i < f.size(); ++i) {
          const auto n = core::toLower(core::trim(f[i]));
          if (n.find("lat") == 0) lat_col = static_cast<int>(i);
          if (n.find("lon") == 0) lon_col = static_cast<int>(i);
        }
        if (lat_col < 0 || lon_col < 0) break;
        continue;
      }
      if (static_cast<int>(f.size()) <= std::max(lat_col, lon_col)) continue;
      const auto la = core::parseDouble(f[lat_col]), lo = core::parseDouble(f[lon_col]);
      if (la && lo) ll.emplace_back(*lo, *la);
    }
    if (!ll.empty()) {
      // Equirectangular metres about the first point, so the shape is true.
      const double lat0 = ll.front().second * M_PI / 180, lon0 = ll.front().first;
      Plot plot("geo track (metres east / north of the first frame)", "east [m]", "north [m]", 520, 420);
      plot.equalAspect();
      std::vector<std::pair<double, double>> en;
      for (const auto& [lon, lat] : ll)
        en.emplace_back((lon - lon0) * M_PI / 180 * 6378137.0 * std::cos(lat0), (lat - ll.front().second) * M_PI / 180 * 6378137.0);
      for (const auto& [e, n] : en) plot.extend(e, n);
      plot.frame();
      plot.polyline(en, color(2), 2);
      b << plot.svg();
    }
  }
  // Time per frame.
  if (fs::is_regular_file(dir / "frames.csv")) {
    std::ifstream in(dir / "frames.csv");
    std::string header;
    std::getline(in, header);
    const auto cols = core::split(header, ",");
    const auto it = std::find(cols.begin(), cols.end(), "ms_total");
    if (it != cols.end()) {
      const size_t k = static_cast<size_t>(it - cols.begin());
      std::vector<std::pair<double, double>> pts;
      for (std::string line; std::getline(in, line);) {
        const auto f = core::split(line, ",");
        if (f.size() > k)
          if (auto v = core::parseDouble(f[k])) pts.emplace_back(static_cast<double>(pts.size()), *v);
      }
      if (!pts.empty()) {
        Plot plot("time per frame", "frame", "ms", 620, 300);
        for (const auto& [x, y] : pts) plot.extend(x, y);
        plot.extend(0, 0);
        plot.frame();
        plot.polyline(pts, color(1), 1);
        b << plot.svg();
      }
    }
  }
  b << "</div>\n";
  if (fs::is_regular_file(dir / "map" / "grid.pgm")) {
    const std::string uri = imageDataUri(dir / "map" / "grid.pgm");
    if (!uri.empty()) b << "<h2>Occupancy grid</h2><img alt=\"occupancy grid\" src=\"" << uri << "\" style=\"max-width:900px\">\n";
  }
  b << "<details><summary>summary.json</summary><pre>" << esc(summary.dump(2)) << "</pre></details>\n";
  if (fs::is_regular_file(dir / "config_effective.ini"))
    b << "<details><summary>effective config</summary><pre>" << esc(readText(dir / "config_effective.ini")) << "</pre></details>\n";
  return page("Orbis run " + fs::absolute(dir).filename().string(), b.str());
}

}  // namespace

void writeReport(const std::string& folder, const std::string& html_path) {
  const fs::path dir(folder);
  std::string html;
  try {
    if (fs::is_regular_file(dir / "results.json"))
      html = sweepReport(dir);
    else if (fs::is_regular_file(dir / "summary.json"))
      html = runReport(dir);
    else
      throw core::InputError(folder + ": neither a sweep folder (results.json) nor a run folder (summary.json)");
  } catch (const json::exception& e) {
    throw core::InputError(folder + ": unreadable results: " + e.what());
  }
  core::writeFileAtomically(html_path, {&html}, "the report");
}

}  // namespace orbis::sweep
