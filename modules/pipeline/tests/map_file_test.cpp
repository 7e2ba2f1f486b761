// The .orbismap file: an Atlas through the file and back, and every kind of file it must refuse.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "orbis/core/Error.h"
#include "orbis/map/MapSerial.h"
#include "orbis/core/Binary.h"
#include "orbis/pipeline/MapFile.h"

namespace fs = std::filesystem;

namespace orbis::pipeline {
namespace {

const map::Camera kCamera{450, 450, 320, 240, 0.12, 640, 480};

map::Frame frame(long id, double x, int n = 40) {
  map::Frame f;
  f.id = id;
  f.time_s = 100 + 0.5 * static_cast<double>(id);
  for (int i = 0; i < n; ++i) f.features.keypoints.emplace_back(static_cast<float>(10 + 7 * i), static_cast<float>(30 + 5 * i), 31.f, 12.f * i, 1.f, i % 4);
  f.features.descriptors = cv::Mat(n, 32, CV_8U);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 32; ++j) f.features.descriptors.at<uint8_t>(i, j) = static_cast<uint8_t>((id * 7 + i * 13 + j * 3) & 255);
  f.u_right.assign(static_cast<size_t>(n), 100.0);
  f.depth_m.assign(static_cast<size_t>(n), 3.0);
  f.close.assign(static_cast<size_t>(n), true);
  f.map_points.assign(static_cast<size_t>(n), -1);
  f.outlier.assign(static_cast<size_t>(n), false);
  f.bow = {{static_cast<int>(id % 5), 0.6}, {42, 0.4}};
  Eigen::Isometry3d T_wc = Eigen::Isometry3d::Identity();
  T_wc.translation() = Eigen::Vector3d(x, 0, 0);
  f.T_cw = T_wc.inverse();
  f.buildGrid(kCamera);
  return f;
}

void fillMap(map::Map& m, int keyframes) {
  std::vector<long> kfs;
  for (int k = 0; k < keyframes; ++k) {
    const long id = m.addKeyFrame(frame(k, 0.4 * k));
    m.addToDatabase(id);
    kfs.push_back(id);
  }
  for (int i = 0; i < 30; ++i) {
    const long p = m.addMapPoint(Eigen::Vector3d(0.2 * i, 0.1, 4.0), kfs[0], i);
    m.keyframe(kfs[0]).map_points[static_cast<size_t>(i)] = p;
    m.point(p).descriptor = m.keyframe(kfs[0]).features.descriptors.row(i).clone();
    for (size_t k = 1; k < kfs.size(); ++k) {
      m.addObservation(p, kfs[k], i);
      m.keyframe(kfs[k]).map_points[static_cast<size_t>(i)] = p;
    }
  }
  for (long k : kfs) m.updateConnections(k);
}

struct Saved {
  fs::path dir;
  std::string path;
  Saved() : dir(fs::temp_directory_path() / ("orbis_mapfile_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
                                               ::testing::UnitTest::GetInstance()->current_test_info()->name())) {
    fs::remove_all(dir);
    fs::create_directories(dir);
    path = (dir / "map.orbismap").string();
  }
  ~Saved() { fs::remove_all(dir); }
};

std::string bytesOf(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
void writeBytes(const std::string& p, const std::string& b) { std::ofstream(p, std::ios::binary) << b; }

/** An Atlas with two maps (ids 4 and 5), geo-referenced, saved to `path`. */
void saveTwoMaps(const std::string& path, const mapping::MapBuilder* dense = nullptr) {
  map::Atlas atlas(4);
  {
    const int a = atlas.createMap();
    auto w = atlas.write(a);
    fillMap(*w, 5);
    w->setBadKeyFrame(map::makeId(a, 4));
  }
  {
    const int b = atlas.createMap();
    fillMap(*atlas.write(b), 3);
  }
  MapFileSource src;
  src.atlas = &atlas;
  src.current_map = 5;
  src.camera = kCamera;
  src.enu_origin = Eigen::Vector3d(36.72, -4.42, 20.0);
  gnss::Alignment al;
  al.valid = true;
  al.status = "pose graph";
  al.R = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  al.t = Eigen::Vector3d(10, -5, 1);
  al.pairs = al.inliers = 40;
  src.alignments[4] = al;
  src.alignments[5] = gnss::Alignment{};
  src.dense = dense;
  src.rawlog = "sim.rawlog";
  saveMapFile(path, src);
}

TEST(MapFile, AtlasRoundTrip) {
  Saved s;
  saveTwoMaps(s.path);
  EXPECT_FALSE(fs::exists(s.path + ".part"));
  const MapFile f = MapFile::read(s.path);
  EXPECT_EQ(f.version(), kMapFileVersion);
  EXPECT_EQ(f.firstMapId(), 4);
  EXPECT_EQ(f.currentMap(), 5);
  EXPECT_EQ(f.vocabularyFingerprint(), 0u);
  ASSERT_TRUE(f.enuOrigin());
  EXPECT_EQ(*f.enuOrigin(), Eigen::Vector3d(36.72, -4.42, 20.0));
  ASSERT_EQ(f.alignments().size(), 2u);
  EXPECT_TRUE(f.alignments().at(4).valid);
  EXPECT_EQ(f.alignments().at(4).R, Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix());
  EXPECT_FALSE(f.alignments().at(5).valid);
  EXPECT_EQ(f.camera().fx, kCamera.fx);
  EXPECT_FALSE(f.hasDenseMaps());
  // The maps equal the ones saved (built again the same way).
  map::Atlas loaded(f.firstMapId());
  f.loadInto(loaded);
  ASSERT_EQ(loaded.mapIds(), (std::vector<int>{4, 5}));
  map::Atlas expected(4);
  {
    const int a = expected.createMap();
    auto w = expected.write(a);
    fillMap(*w, 5);
    w->setBadKeyFrame(map::makeId(a, 4));
  }
  fillMap(*expected.write(expected.createMap()), 3);
  for (int id : {4, 5}) EXPECT_EQ(map::MapSerial::difference(*loaded.read(id), *expected.read(id)), "") << "map " << id;
  const auto d = f.describe();
  EXPECT_EQ(d["maps"][0]["keyframes"].get<int>(), 4);
  EXPECT_EQ(d["maps"][0]["keyframes_culled"].get<int>(), 1);
  EXPECT_EQ(d["maps"][1]["map_points"].get<int>(), 30);
  EXPECT_EQ(d["maps"][0]["alignment"]["status"].get<std::string>(), "pose graph");
  // Maps load only into a new Atlas that starts at the file's first id.
  map::Atlas wrong(0);
  EXPECT_THROW(f.loadInto(wrong), core::Error);
}

TEST(MapFile, DenseMapsRoundTrip) {
  Saved s;
  mapping::MapBuilder dense(mapping::MappingParams{}, mapping::CloudParams{}, mapping::GridParams{}, mapping::OctomapParams{}, kCamera);
  std::vector<Eigen::Vector3f> scan;
  for (int i = 0; i < 500; ++i) scan.emplace_back(2.0f + 0.01f * i, 0.5f * std::sin(0.1f * i), 0.3f);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.5, 0, 1.9);
  dense.addScan(101.0, T, scan);
  saveTwoMaps(s.path, &dense);
  const MapFile f = MapFile::read(s.path);
  ASSERT_TRUE(f.hasDenseMaps());
  mapping::MapBuilder back(mapping::MappingParams{}, mapping::CloudParams{}, mapping::GridParams{}, mapping::OctomapParams{}, kCamera);
  f.loadDense(back);
  EXPECT_EQ(back.scans(), 1u);
  core::BinaryWriter a, b;
  dense.save(a);
  back.save(b);
  EXPECT_EQ(a.bytes(), b.bytes());
}

void expectRefused(const std::string& path, const std::string& words) {
  try {
    MapFile::read(path);
    ADD_FAILURE() << path << " was read; expected a refusal mentioning '" << words << "'";
  } catch (const core::InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path), std::string::npos) << what;
    EXPECT_NE(what.find(words), std::string::npos) << what;
  }
}

TEST(MapFile, RefusesForeignTruncatedCorruptAndNewerFiles) {
  Saved s;
  saveTwoMaps(s.path);
  const std::string good = bytesOf(s.path);
  const std::string p = (s.dir / "bad.orbismap").string();
  writeBytes(p, "ORBISVOC and then some");
  expectRefused(p, "not an Orbis map file");
  writeBytes(p, good.substr(0, good.size() - 100));
  expectRefused(p, "truncated");
  writeBytes(p, good.substr(0, 20));
  expectRefused(p, "truncated");
  std::string flipped = good;
  flipped[good.size() / 2] ^= 0x10;
  writeBytes(p, flipped);
  expectRefused(p, "checksum");
  std::string newer = good;
  const uint32_t v = kMapFileVersion + 1;
  std::memcpy(newer.data() + 8, &v, 4);
  writeBytes(p, newer);
  expectRefused(p, "newer Orbis");
  expectRefused((s.dir / "absent.orbismap").string(), "cannot open");
}

TEST(MapFile, ADescriptorSizeBeyondTheSectionIsRefusedBeforeItIsAllocated) {
  // fuzz_mapfile's finding: a descriptor matrix of 16M x 65536 (within the per-field bounds)
  // made OpenCV allocate a terabyte and throw outside core::Error. Here the first matrix of the
  // file gets 2^24 rows and the checksum is made right again, so only the size check can refuse.
  Saved s;
  saveTwoMaps(s.path);
  std::string bytes = bytesOf(s.path);
  const char pattern[8] = {32, 0, 0, 0, 0, 0, 0, 0};  // cols = 32, type = CV_8U
  const size_t at = bytes.find(std::string(pattern, 8), 32);
  ASSERT_NE(at, std::string::npos);
  const int32_t rows = 1 << 24;
  std::memcpy(bytes.data() + at - 4, &rows, 4);
  const uint64_t sum = core::fnv1a64(bytes.data() + 32, bytes.size() - 32);
  std::memcpy(bytes.data() + 24, &sum, 8);
  const std::string p = (s.dir / "huge.orbismap").string();
  writeBytes(p, bytes);
  const MapFile f = MapFile::read(p);  // the header and checksum are fine
  map::Atlas atlas(f.firstMapId());
  try {
    f.loadInto(atlas);
    ADD_FAILURE() << "a 16M-row descriptor matrix was loaded";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("corrupt size of"), std::string::npos) << e.what();
  }
}

TEST(MapFile, RefusesAnotherVocabularyAndAnotherCamera) {
  Saved s;
  saveTwoMaps(s.path);
  const MapFile f = MapFile::read(s.path);
  EXPECT_NO_THROW(f.checkVocabulary(nullptr, ""));  // built without one, used without one
  std::vector<cv::Mat> images;
  for (int k = 0; k < 3; ++k) images.push_back(frame(k, 0, 60).features.descriptors);
  features::VocabularyParams vp;
  vp.branching = 3;
  vp.depth = 2;
  const auto voc = features::Vocabulary::train(images, vp);
  try {
    f.checkVocabulary(&voc, "/somewhere/other.voc");
    ADD_FAILURE() << "a map built without a vocabulary accepted one";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("other.voc"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(f.checkCamera(kCamera, "log.rawlog"));
  map::Camera other = kCamera;
  other.baseline_m = 0.5;
  EXPECT_THROW(f.checkCamera(other, "log.rawlog"), core::InputError);
  other = kCamera;
  other.width = 1280;
  EXPECT_THROW(f.checkCamera(other, "log.rawlog"), core::InputError);
}

}  // namespace
}  // namespace orbis::pipeline
