// orbis vocab train -o voc.bin <image folders or rawlogs...>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationStereoImages.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "AppConfig.h"
#include "Interrupt.h"
#include "Verbs.h"
#include "orbis/core/Error.h"
#include "orbis/core/Strings.h"
#include "orbis/features/OrbExtractor.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/io/Rawlog.h"

namespace fs = std::filesystem;

namespace orbis::app {

Runner addVocabVerb(CLI::App& app, CommonOptions& common) {
  auto* vocab = app.add_subcommand("vocab", "Bag-of-words vocabularies");
  vocab->require_subcommand(1);
  auto* cmd = vocab->add_subcommand("train", "Train a vocabulary on ORB descriptors of image folders and/or rawlogs");
  struct Options {
    std::vector<std::string> inputs;
    std::string output;
    int every = 5;
  };
  auto o = std::make_shared<Options>();
  cmd->add_option("inputs", o->inputs, "folders of PNG/JPEG images, or rawlogs (left/mono images)")->required();
  cmd->add_option("-o,--output", o->output, "vocabulary file to write")->required();
  cmd->add_option("--every", o->every, "use every n-th image of each input")->check(CLI::PositiveNumber);
  addCommonOptions(cmd, common);
  return [o, &common]() {
    AppConfig cfg(common.config_path, common.overrides);
    const auto orb_params = cfg.get<features::OrbParams>();
    const auto voc_params = cfg.get<features::VocabularyParams>();
    features::OrbExtractor orb(orb_params);
    installStopHandlers();
    auto checkStop = [] {
      if (stopRequested()) throw core::Interrupted("interrupted while reading the images: no vocabulary written");
    };
    std::vector<cv::Mat> descriptors;
    size_t images = 0;
    auto use = [&](const cv::Mat& img) {
      if (images++ % static_cast<size_t>(o->every) != 0) return;
      cv::Mat grey = img;
      if (img.channels() == 3) cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
      auto f = orb.extract(grey);
      if (f.descriptors.rows > 0) descriptors.push_back(f.descriptors);
    };
    for (const auto& in : o->inputs) {
      if (fs::is_directory(in)) {
        std::vector<fs::path> files;
        for (const auto& e : fs::recursive_directory_iterator(in)) {
          const auto ext = core::toLower(e.path().extension().string());
          if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg")) files.push_back(e.path());
        }
        std::sort(files.begin(), files.end());
        for (const auto& f : files) {
          checkStop();
          const cv::Mat img = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
          if (img.empty()) throw core::InputError(f.string() + ": cannot read image");
          use(img);
        }
      } else {
        io::RawlogReader reader(in);
        io::RawlogItem item;
        while (reader.next(item)) {
          checkStop();
          const mrpt::img::CImage* img = nullptr;
          if (auto st = std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(item.observation)) img = &st->imageLeft;
          if (auto im = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(item.observation)) img = &im->image;
          if (!img) continue;
          use(img->asCvMat<cv::Mat>(mrpt::img::SHALLOW_COPY).clone());
          const_cast<mrpt::img::CImage*>(img)->unload();
        }
      }
    }
    if (descriptors.empty()) throw core::InputError("vocab train: no images found in the inputs");
    size_t n = 0;
    for (const auto& d : descriptors) n += static_cast<size_t>(d.rows);
    std::fprintf(stderr, "vocab train: %zu images, %zu descriptors, k=%d, depth=%d...\n", descriptors.size(), n,
                 voc_params.branching, voc_params.depth);
    const auto voc = features::Vocabulary::train(descriptors, voc_params, &stopFlag());
    const fs::path out(o->output);
    if (out.has_parent_path()) fs::create_directories(out.parent_path());
    voc.save(o->output);
    std::printf("vocabulary: %zu words from %zu images (%zu descriptors) -> %s\n", voc.words(), descriptors.size(), n,
                o->output.c_str());
    return 0;
  };
}

}  // namespace orbis::app
