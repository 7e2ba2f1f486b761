// The onnx holistic descriptor: a network made by tests/make_onnx.py (block means of the input,
// so its output is known), run through OpenCV's DNN module; maps built with it are version 2,
// carry the model's fingerprint, and refuse another model.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>

#include "orbis/appearance/AppearanceMap.h"
#include "orbis/appearance/AppearanceParams.h"
#include "orbis/core/Error.h"

namespace fs = std::filesystem;
using namespace orbis;
using namespace orbis::appearance;

namespace {

/** A Python that has the onnx package (Debian's python3-onnx is in /usr/bin/python3's path; a
 * python3 earlier in PATH, e.g. pyenv's, may not have it). Empty when none. */
std::string onnxPython() {
  for (const char* py : {"/usr/bin/python3", "python3"})
    if (std::system((std::string(py) + " -c 'import onnx' > /dev/null 2>&1").c_str()) == 0) return py;
  return "";
}
bool haveOnnxPython() { return !onnxPython().empty(); }

#define REQUIRE_ONNX_PYTHON()                                                                                  \
  do {                                                                                                         \
    if (!haveOnnxPython()) {                                                                                   \
      std::fprintf(stderr, "\n*** SKIPPING: python3-onnx not installed (scripts/setup.sh installs it) ***\n\n"); \
      GTEST_SKIP() << "python3-onnx not installed";                                                            \
    }                                                                                                          \
  } while (0)

struct Folder {
  fs::path dir;
  Folder() {
    dir = fs::temp_directory_path() / ("orbis_onnx_test_" + std::to_string(::getpid()) + "_" +
                                       ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~Folder() { fs::remove_all(dir); }
  std::string model(const std::string& name, int c, int h, int w, int k) const {
    const fs::path out = dir / name;
    const std::string cmd = onnxPython() + " " + (fs::path(ORBIS_SOURCE_DIR) / "modules/appearance/tests/make_onnx.py").string() + " " +
                            out.string() + " " + std::to_string(c) + " " + std::to_string(h) + " " + std::to_string(w) + " " +
                            std::to_string(k);
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    return out.string();
  }
};

cv::Mat texture(int seed, int type = CV_8UC3) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> x(0, 319), v(20, 235);
  cv::Mat img(240, 320, type, cv::Scalar::all(100));
  for (int i = 0; i < 30; ++i) {
    const cv::Point p(x(rng), x(rng) % 240);
    cv::circle(img, p, 5 + x(rng) % 40, cv::Scalar(v(rng), v(rng), v(rng)), cv::FILLED);
  }
  return img;
}

/** Block means of the (pixel - mean) * scale image at the network's input size, channel-major
 * (C, H, W) as the network flattens them, normalised. */
Eigen::VectorXf expected(const cv::Mat& image, int h, int w, int k, double scale, double mean, bool rgb) {
  cv::Mat small;
  cv::resize(image, small, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  std::vector<cv::Mat> ch;
  cv::split(small, ch);
  if (rgb) std::swap(ch.front(), ch.back());
  Eigen::VectorXf v(static_cast<Eigen::Index>(ch.size()) * (h / k) * (w / k));
  Eigen::Index i = 0;
  for (const auto& c : ch) {
    cv::Mat f;
    c.convertTo(f, CV_64F);
    for (int by = 0; by < h / k; ++by)
      for (int bx = 0; bx < w / k; ++bx) v[i++] = static_cast<float>((cv::mean(f(cv::Rect(bx * k, by * k, k, k)))[0] - mean) * scale);
  }
  return v.normalized();
}

DescriptorSpec onnxSpec(const std::string& model, const std::string& input, int h, int w) {
  DescriptorSpec s;
  s.type = "onnx";
  s.onnx_file = model;
  s.onnx_input = input;
  s.width_px = w;
  s.height_px = h;
  s.onnx_scale = 1.0 / 64;
  s.onnx_mean = 100;
  return s;
}

}  // namespace

TEST(OnnxDescriptor, TheNetworksOutputIsTheDescriptorForGreyBgrAndRgbInput) {
  REQUIRE_ONNX_PYTHON();
  Folder f;
  const std::string grey_model = f.model("grey.onnx", 1, 64, 96, 8);
  const std::string colour_model = f.model("colour.onnx", 3, 64, 96, 8);
  const cv::Mat colour = texture(3);
  cv::Mat grey;
  cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
  {
    const DescriptorSpec s = resolveDescriptor(onnxSpec(grey_model, "grey", 64, 96));
    EXPECT_EQ(s.onnx_dims, 8 * 12);
    EXPECT_EQ(s.onnx_fingerprint.size(), 16u);
    const Eigen::VectorXf got = describeImage(grey, s);
    EXPECT_LT((got - expected(grey, 64, 96, 8, 1.0 / 64, 100, false)).cwiseAbs().maxCoeff(), 1e-5);
    // A colour image for a grey network is made grey first.
    EXPECT_LT((describeImage(colour, s) - got).cwiseAbs().maxCoeff(), 1e-5);
  }
  for (const std::string input : {"bgr", "rgb"}) {
    SCOPED_TRACE(input);
    const DescriptorSpec s = resolveDescriptor(onnxSpec(colour_model, input, 64, 96));
    EXPECT_EQ(s.onnx_dims, 3 * 8 * 12);
    EXPECT_LT((describeImage(colour, s) - expected(colour, 64, 96, 8, 1.0 / 64, 100, input == "rgb")).cwiseAbs().maxCoeff(), 1e-5);
  }
  // The same image twice: the same numbers (a deterministic pipeline).
  const DescriptorSpec s = resolveDescriptor(onnxSpec(colour_model, "bgr", 64, 96));
  EXPECT_EQ(describeImage(colour, s), describeImage(colour, s));
}

TEST(OnnxDescriptor, AMapIsVersionTwoWithTheModelsFingerprintAndRefusesAnotherModel) {
  REQUIRE_ONNX_PYTHON();
  Folder f;
  const std::string model = f.model("m.onnx", 3, 48, 64, 4);
  const std::string other = f.model("other.onnx", 3, 48, 64, 8);
  {
    std::ofstream csv(f.dir / "images.csv");
    csv << "file,latitude_deg,longitude_deg\n";
    for (int k = 0; k < 12; ++k) {
      cv::imwrite((f.dir / ("p" + std::to_string(k) + ".png")).string(), texture(100 + k));
      csv << "p" << k << ".png," << 36.72 + 1e-4 * k << "," << -4.42 << "\n";
    }
  }
  AppearanceParams p;
  p.descriptor = "onnx";
  p.onnx_file = model;
  p.onnx_input = "bgr";
  p.image_width_px = 64;
  p.image_height_px = 48;
  BuildOptions o;
  o.descriptor = p.spec();
  o.pca_dims = 0;
  const AppearanceMap m = AppearanceMap::build(listGeoImages((f.dir / "images.csv").string()), o);
  EXPECT_EQ(m.dims(), 3 * 12 * 16);
  const fs::path path = f.dir / "m.appmap";
  m.write(path.string());
  {
    std::ifstream in(path, std::ios::binary);
    char head[12];
    in.read(head, 12);
    uint32_t version = 0;
    std::memcpy(&version, head + 8, 4);
    EXPECT_EQ(version, 2u);
  }
  AppearanceMap back = AppearanceMap::read(path.string());
  EXPECT_TRUE(back.descriptor() == m.descriptor());
  EXPECT_EQ(back.descriptor().onnx_dims, m.dims());
  EXPECT_EQ(back.summary()["version"], 2);
  EXPECT_NE(back.summary()["descriptor"].get<std::string>().find("onnx"), std::string::npos);
  // Every map image, described again as a query, is its own column.
  for (int k = 0; k < 12; ++k) {
    const Eigen::VectorXf q = back.describe(cv::imread((f.dir / ("p" + std::to_string(k) + ".png")).string(), cv::IMREAD_COLOR));
    EXPECT_NEAR(q.dot(back.descriptors().col(k)), 1.0, 1e-5) << k;
  }
  // The model moved: the run names its new path, and the fingerprint still matches.
  fs::copy_file(model, f.dir / "moved.onnx");
  back.setOnnxFile((f.dir / "moved.onnx").string());
  EXPECT_NO_THROW(back.describe(texture(1)));
  // Another model: refused, naming both fingerprints.
  back.setOnnxFile(other);
  try {
    back.describe(texture(1));
    FAIL() << "another model was accepted";
  } catch (const core::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("not the one the appearance map was built with"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(back.descriptor().onnx_fingerprint), std::string::npos) << e.what();
  }
}

TEST(OnnxDescriptor, AMissingOrForeignModelAndAnOutputOfAnotherLengthAreErrorsNamingTheFile) {
  REQUIRE_ONNX_PYTHON();
  Folder f;
  const std::string model = f.model("m.onnx", 1, 64, 64, 8);
  auto expectError = [&](const DescriptorSpec& s, const std::string& what) {
    try {
      resolveDescriptor(s);
      ADD_FAILURE() << "no error for " << what;
    } catch (const core::Error& e) {
      EXPECT_NE(std::string(e.what()).find(s.onnx_file), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expectError(onnxSpec((f.dir / "none.onnx").string(), "grey", 64, 64), "cannot open");
  std::ofstream(f.dir / "text.onnx") << "not a network\n";
  expectError(onnxSpec((f.dir / "text.onnx").string(), "grey", 64, 64), "not an ONNX model");
  // The map's descriptors have another length than this model gives (another input size).
  DescriptorSpec other_size = onnxSpec(model, "grey", 64, 64);
  other_size.onnx_dims = 16;
  expectError(other_size, "the ONNX model gives 64 numbers, the map's descriptors have 16");
  DescriptorSpec none = onnxSpec("", "grey", 64, 64);
  EXPECT_NE(none.problem().find("onnx_file"), std::string::npos);
}

TEST(OnnxDescriptor, AHogMapIsStillWrittenAsVersionOne) {
  Folder f;
  cv::imwrite((f.dir / "a.png").string(), texture(1, CV_8UC1));
  cv::imwrite((f.dir / "b.png").string(), texture(2, CV_8UC1));
  std::ofstream(f.dir / "i.csv") << "file,lat,lon\na.png,36.7,-4.4\nb.png,36.7001,-4.4\n";
  BuildOptions o;
  o.pca_dims = 0;
  const AppearanceMap m = AppearanceMap::build(listGeoImages((f.dir / "i.csv").string()), o);
  m.write((f.dir / "h.appmap").string());
  std::ifstream in(f.dir / "h.appmap", std::ios::binary);
  char head[12];
  in.read(head, 12);
  uint32_t version = 0;
  std::memcpy(&version, head + 8, 4);
  EXPECT_EQ(version, 1u);
  EXPECT_EQ(AppearanceMap::read((f.dir / "h.appmap").string()).summary()["version"], 1);
}
