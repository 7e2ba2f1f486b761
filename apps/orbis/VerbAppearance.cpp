// orbis appearance build -i <photo folder | images.csv> -o city.appmap
// orbis appearance query -m city.appmap image.jpg [...]
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iostream>

#include <opencv2/imgcodecs.hpp>

#include "AppConfig.h"
#include "Interrupt.h"
#include "Verbs.h"
#include "orbis/appearance/AppearanceMap.h"
#include "orbis/appearance/AppearanceParams.h"
#include "orbis/appearance/PlaceRecognition.h"
#include "orbis/core/Error.h"

namespace orbis::app {

Runner addAppearanceVerb(CLI::App& app, CommonOptions& common) {
  auto* verb = app.add_subcommand("appearance", "Appearance maps (AGA-SLAM): geo-tagged images as holistic descriptors");
  verb->require_subcommand(1);
  struct Options {
    std::string input, output, map;
    std::vector<std::string> images;
    bool build = false;
  };
  auto o = std::make_shared<Options>();
  auto* build = verb->add_subcommand("build", "Build an appearance map from geo-tagged photos (EXIF GPS) or a CSV of image,lat,lon[,alt][,heading]");
  build->add_option("-i,--input", o->input, "folder of geo-tagged JPEG/PNG photos, or a CSV (the simulator's street_images.csv is one)")->required();
  build->add_option("-o,--output", o->output, "the .appmap to write")->required();
  addCommonOptions(build, common);
  build->callback([o] { o->build = true; });
  auto* query = verb->add_subcommand("query", "Recognise images in an appearance map ([appearance] method); one JSON line per image");
  query->add_option("-m,--map", o->map, "the .appmap")->required()->check(CLI::ExistingFile);
  query->add_option("images", o->images, "images to recognise")->required();
  addCommonOptions(query, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    const auto p = cfg.get<appearance::AppearanceParams>();
    if (o->build) {
      std::vector<std::string> skipped;
      const auto images = appearance::listGeoImages(o->input, &skipped);
      if (!skipped.empty())
        std::fprintf(stderr, "appearance build: %zu images without GPS left out (first: %s)\n", skipped.size(), skipped.front().c_str());
      installStopHandlers();
      appearance::BuildOptions b;
      b.descriptor = p.spec();
      b.pca_dims = p.pca_dims;
      const bool tty = isatty(2) && !common.quiet;
      b.progress = [tty](size_t done, size_t total) {
        if (tty && (done % 20 == 0 || done == total)) std::fprintf(stderr, "\r  %zu / %zu images", done, total);
        if (tty && done == total) std::fprintf(stderr, "\n");
        return !stopRequested();
      };
      const auto m = appearance::AppearanceMap::build(images, b);
      m.write(o->output);
      const auto s = appearance::AppearanceMap::read(o->output).summary();
      std::printf("appearance map: %zu places, %s, projection %s, extent %.0f x %.0f m -> %s\n", m.size(), m.descriptor().text().c_str(),
                  s["projection"].get<std::string>().c_str(), s["extent_m"]["east"].get<double>(), s["extent_m"]["north"].get<double>(),
                  o->output.c_str());
      return 0;
    }
    auto m = appearance::AppearanceMap::read(o->map);
    if (m.descriptor().type == "onnx" && !p.onnx_file.empty()) m.setOnnxFile(p.onnx_file);
    const bool colour = m.descriptor().type == "onnx" && m.descriptor().onnx_input != "grey";
    const appearance::PlaceRecognizer pr(m, p.recognizer());
    for (const auto& path : o->images) {
      const cv::Mat img = cv::imread(path, colour ? cv::IMREAD_COLOR : cv::IMREAD_GRAYSCALE);
      if (img.empty()) throw core::InputError(path + ": missing or not an image");
      const auto r = pr.queryOnce(m.describe(img));
      nlohmann::json j = {{"image", path}, {"match", r.match}, {"similarity", r.similarity}, {"cosine", r.cosine},
                          {"cosine_top1", r.cosine_top1}, {"iterations", r.iterations}, {"ms", r.ms}};
      if (r.match >= 0) {
        const auto& e = m.entries()[static_cast<size_t>(r.match)];
        j["entry"] = {{"image", e.image}, {"latitude_deg", e.latitude_deg}, {"longitude_deg", e.longitude_deg}};
      }
      std::cout << j.dump() << "\n";
    }
    return 0;
  };
}

}  // namespace orbis::app
