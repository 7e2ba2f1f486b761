/** \file Plot.h
 * Small PNG line/scatter plots drawn with OpenCV (no GUI): axes with ticks, equal-aspect option
 * for maps, a legend. Enough for trajectory and GPS-track plots that open anywhere.
 */
#pragma once

#include <array>
#include <string>
#include <vector>

namespace orbis::plot {

using Color = std::array<unsigned char, 3>;  ///< RGB
inline constexpr Color kBlue{31, 119, 180}, kOrange{255, 127, 14}, kGreen{44, 160, 44},
    kRed{214, 39, 40}, kPurple{148, 103, 189}, kGrey{127, 127, 127}, kBrown{140, 86, 75};
/** The i-th colour of a fixed palette. */
Color paletteColor(size_t i);

class LinePlot {
 public:
  LinePlot(int width_px, int height_px, std::string title);
  void setLabels(std::string x_label, std::string y_label);
  /** Same metres per pixel on both axes (maps, trajectories). */
  void setEqualAspect(bool equal) { equal_aspect_ = equal; }
  void addLine(const std::vector<double>& x, const std::vector<double>& y, Color color,
               const std::string& label, int thickness = 2);
  void addPoints(const std::vector<double>& x, const std::vector<double>& y, Color color,
                 const std::string& label, int radius = 3);
  /** Writes the PNG; throws core::Error if the file cannot be written. */
  void save(const std::string& path) const;

 private:
  struct Series {
    std::vector<double> x, y;
    Color color;
    std::string label;
    bool points;
    int size;
  };
  int width_, height_;
  std::string title_, x_label_, y_label_;
  bool equal_aspect_ = false;
  std::vector<Series> series_;
};

/** "Nice" tick values covering [lo, hi] with about `count` ticks. */
std::vector<double> niceTicks(double lo, double hi, int count);

}  // namespace orbis::plot
