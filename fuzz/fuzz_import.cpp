// Fuzzes every text (and EXIF) format the importers and evaluators read from users' files: the
// first byte picks the format, the rest is the file. Anything must end in a result or a
// core::Error (InputError / ConfigError naming the file); another exception, a crash or a
// sanitizer report is a finding. Inputs go through files because the readers take paths.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "orbis/core/Error.h"
#include "orbis/io/Exif.h"
#include "orbis/io/Importers.h"
#include "orbis/io/Sensors.h"
#include "orbis/io/Time.h"
#include "orbis/io/Trajectory.h"

namespace fs = std::filesystem;
using namespace orbis;

namespace {

// A 1x1 grey PNG, for the dataset layouts that need an image beside the fuzzed file.
const unsigned char kPng[] = {0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52, 0x00,
                              0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x00, 0x00, 0x00, 0x00, 0x3a, 0x7e, 0x9b, 0x55, 0x00,
                              0x00, 0x00, 0x0a, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9c, 0x63, 0x60, 0x00, 0x00, 0x00, 0x02, 0x00, 0x01,
                              0x48, 0xaf, 0xa4, 0x71, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82};

const char kCalib[] = "P0: 707.0912 0 601.8873 0 0 707.0912 183.1104 0 0 0 1 0\nP1: 707.0912 0 601.8873 -379.8145 0 707.0912 183.1104 0 0 0 1 0\n";
const char kYaml[] =
    "%YAML:1.0\nT_BS:\n  cols: 4\n  rows: 4\n  data: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\nresolution: [1, 1]\n"
    "intrinsics: [100, 100, 0.5, 0.5]\ndistortion_model: radial-tangential\ndistortion_coefficients: [0, 0, 0, 0]\n";
const char kOxts[] = "49.0 8.4 110 0.01 0.02 1.5 5 0.1 5 0.1 0 0.1 0.2 9.8 0.1 0.2 9.8 0 0 0.01 0 0 0.01 0.5 0.5 4 0 3 3 0\n";

const fs::path& root() {
  // One folder per process, removed when the fuzzer exits (also after a crash is written out).
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("orbis_fuzz_import_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    std::atexit([] { fs::remove_all(root()); });
    return d;
  }();
  return dir;
}

void put(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << bytes;
}
void putPng(const fs::path& p) { put(p, std::string(reinterpret_cast<const char*>(kPng), sizeof(kPng))); }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int format = data[0] % 13;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  const fs::path d = root() / "case";
  fs::remove_all(d);
  fs::create_directories(d);
  const io::ImportParams params;
  try {
    switch (format) {
      case 0: put(d / "t.tum", text); io::readTum((d / "t.tum").string()); break;
      case 1: put(d / "p.txt", text); io::readKitti((d / "p.txt").string()); break;
      case 2: put(d / "gt.csv", text); io::readEurocGroundTruth((d / "gt.csv").string()); break;
      case 3: put(d / "any.txt", text); io::readTrajectory((d / "any.txt").string()); break;
      case 4: put(d / "gps.csv", text); io::importCsv({(d / "gps.csv").string()}, (d / "o.rawlog").string(), params); break;
      case 5: put(d / "imu.csv", text); io::importCsv({(d / "imu.csv").string()}, (d / "o.rawlog").string(), params); break;
      case 6: put(d / "x.jpg", text); io::readExif((d / "x.jpg").string()); break;
      case 7:  // KITTI calib.txt
      case 8:  // KITTI times.txt
        putPng(d / "k/image_0/000000.png");
        putPng(d / "k/image_1/000000.png");
        put(d / "k/calib.txt", format == 7 ? text : kCalib);
        put(d / "k/times.txt", format == 8 ? text : "0.0\n");
        io::importKitti((d / "k").string(), (d / "o.rawlog").string(), "", params);
        break;
      case 9:  // EuRoC cam0/sensor.yaml
        putPng(d / "e/mav0/cam0/data/1000.png");
        putPng(d / "e/mav0/cam1/data/1000.png");
        put(d / "e/mav0/cam0/data.csv", "#timestamp [ns],filename\n1000,1000.png\n");
        put(d / "e/mav0/cam1/data.csv", "#timestamp [ns],filename\n1000,1000.png\n");
        put(d / "e/mav0/cam0/sensor.yaml", text);
        put(d / "e/mav0/cam1/sensor.yaml", kYaml);
        io::importEuroc((d / "e").string(), (d / "o.rawlog").string(), "", "camera", params);
        break;
      case 10:  // KITTI OXTS data file
      case 11:  // and timestamps.txt
        put(d / "x/oxts/data/0000000000.txt", format == 10 ? text : kOxts);
        put(d / "x/oxts/timestamps.txt", format == 11 ? text : "2011-09-29 13:00:00.000000000\n");
        io::importKittiOxts((d / "x").string(), (d / "o.rawlog").string(), (d / "gt.tum").string(), params);
        break;
      default: {  // the small parsers behind them
        int64_t ns = 0;
        io::parseDateTimeUtc(text, ns);
        io::parseExifDateTime(text, ns);
        io::parsePose6(text, "fuzz_pose");
      }
    }
  } catch (const core::Error&) {
  }
  return 0;
}
