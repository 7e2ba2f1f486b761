// Vocabulary training, round trip, and place recognition on simulated revisits.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "orbis/core/Error.h"
#include "orbis/features/OrbExtractor.h"
#include "orbis/features/Vocabulary.h"
#include "orbis/sim/Simulator.h"

using namespace orbis;

namespace {
struct Lap {
  std::vector<cv::Mat> descriptors;
  std::vector<Eigen::Vector3d> positions;
};

/** Left images every `step_s` along the two-lap loop; lap 2 revisits lap 1. */
Lap render(double t0, double t1, double step_s) {
  sim::SimConfig c;
  static const sim::World world = sim::buildWorld(c);
  static const sim::Route route = sim::buildRoute(c);
  const sim::Renderer renderer(world, sim::cameraModel(c.camera));
  const auto light = sim::lighting(c.photometry);
  features::OrbParams op;
  op.features = 1000;
  features::OrbExtractor orb(op);
  Lap lap;
  for (double t = t0; t < t1; t += step_s) {
    const Eigen::Isometry3d T = route.at(t).pose() * sim::cameraMount(c.camera);
    sim::RenderResult r;
    renderer.render(T, light, r);
    sim::Random rng(static_cast<uint64_t>(t * 1000));
    lap.descriptors.push_back(orb.extract(sim::exposeImage(r.radiance, 1.0, 1.0, 2.0, rng)).descriptors);
    lap.positions.push_back(T.translation());
  }
  return lap;
}
}  // namespace

TEST(Vocabulary, TrainsSavesLoadsAndRecognisesRevisits) {
  sim::SimConfig c;
  const double lap_s = sim::buildRoute(c).duration() / c.route.laps;
  const Lap first = render(5, lap_s - 5, 4.0);
  features::VocabularyParams vp;
  vp.branching = 10;
  vp.depth = 3;
  const auto voc = features::Vocabulary::train(first.descriptors, vp);
  EXPECT_GT(voc.words(), 500u);
  EXPECT_LE(voc.words(), 1000u);
  // Round trip: identical vectors after save/load.
  const auto path = (std::filesystem::temp_directory_path() / ("orbis_voc_" + std::to_string(::getpid()) + ".bin")).string();
  voc.save(path);
  const auto loaded = features::Vocabulary::load(path);
  EXPECT_EQ(loaded.words(), voc.words());
  EXPECT_EQ(voc.transform(first.descriptors[3]), loaded.transform(first.descriptors[3]));
  EXPECT_NEAR(features::Vocabulary::score(voc.transform(first.descriptors[2]), voc.transform(first.descriptors[2])), 1.0, 1e-12);
  // A truncated file is a clear error.
  std::filesystem::resize_file(path, std::filesystem::file_size(path) / 2);
  EXPECT_THROW(features::Vocabulary::load(path), core::InputError);
  // A header claiming 50 million nodes in a 24-byte file: refused before allocating for them.
  {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    const int32_t header[4] = {1, 10, 4, 50000000};
    f.write("ORBISVOC", 8);
    f.write(reinterpret_cast<const char*>(header), sizeof(header));
  }
  try {
    features::Vocabulary::load(path);
    ADD_FAILURE() << "a 24-byte vocabulary of 50 million nodes loaded";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated vocabulary (50000000 nodes need"), std::string::npos) << e.what();
  }
  std::filesystem::remove(path);

  // Place recognition: each second-lap image against all first-lap images; correct if the best
  // match is within 10 m of the true position.
  const Lap second = render(lap_s + 7, 2 * lap_s - 7, 4.0);
  std::vector<features::BowVector> db;
  for (const auto& d : first.descriptors) db.push_back(voc.transform(d));
  int correct = 0;
  for (size_t q = 0; q < second.descriptors.size(); ++q) {
    const auto v = voc.transform(second.descriptors[q]);
    size_t best = 0;
    double best_score = -1;
    for (size_t i = 0; i < db.size(); ++i) {
      const double s = features::Vocabulary::score(v, db[i]);
      if (s > best_score) best_score = s, best = i;
    }
    if ((first.positions[best] - second.positions[q]).norm() < 10.0) ++correct;
  }
  const double precision = static_cast<double>(correct) / second.descriptors.size();
  std::printf("vocabulary: %zu words; top-1 place recognition on %zu revisits: %.1f%% within 10 m\n", voc.words(),
              second.descriptors.size(), 100 * precision);
  // Measured 77.8% (21 of 27) with this 1000-word vocabulary in a city of eight facade textures.
  EXPECT_GT(precision, 0.6);
}
