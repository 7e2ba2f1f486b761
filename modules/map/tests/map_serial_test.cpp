// A map through bytes and back: every field equal, and corrupt bytes refused with the place named.
#include <gtest/gtest.h>

#include "MapTestUtil.h"
#include "orbis/core/Error.h"
#include "orbis/map/MapSerial.h"

namespace orbis::map {
namespace {

/** Three keyframes sharing points, one culled, bags of words in the database, priors. */
void fill(Map& m) {
  std::vector<long> kfs;
  for (int k = 0; k < 4; ++k) {
    Frame f = test::frame(k, Eigen::Vector3d(0.5 * k, 0, 0), 30);
    for (int i = 0; i < 30; ++i) {
      f.features.descriptors.at<uint8_t>(i, i % 32) = static_cast<uint8_t>(k * 31 + i);
      f.u_right[static_cast<size_t>(i)] = i % 3 ? 5.0 + i : -1;
      f.depth_m[static_cast<size_t>(i)] = i % 3 ? 2.0 + 0.1 * i : -1;
      f.close[static_cast<size_t>(i)] = i % 2 == 0;
    }
    f.bow = {{k, 0.5}, {10 + k, 0.25}, {99, 0.25}};
    f.fv = {{1, {0, 1, 2}}, {2, {3, 4}}};
    f.buildGrid(Camera{500, 500, 320, 240, 0.5, 640, 480});
    const long id = m.addKeyFrame(f);
    m.addToDatabase(id);
    kfs.push_back(id);
  }
  for (int i = 0; i < 25; ++i) {
    const long p = m.addMapPoint(Eigen::Vector3d(0.1 * i, -0.2 * i, 5 + 0.01 * i), kfs[0], i);
    m.point(p).descriptor = m.keyframe(kfs[0]).features.descriptors.row(i).clone();
    m.keyframe(kfs[0]).map_points[static_cast<size_t>(i)] = p;
    for (size_t k = 1; k < kfs.size(); ++k) {
      m.addObservation(p, kfs[k], i);
      m.keyframe(kfs[k]).map_points[static_cast<size_t>(i)] = p;
    }
    m.point(p).visible = 3 + i;
    m.point(p).found = 2 + i;
  }
  for (long k : kfs) m.updateConnections(k);
  m.keyframe(kfs[1]).has_position_prior = true;
  m.keyframe(kfs[1]).prior_position = Eigen::Vector3d(1, 2, 3);
  m.keyframe(kfs[2]).has_gravity_prior = true;
  m.keyframe(kfs[2]).prior_down_camera = Eigen::Vector3d(0, 0.9, 0.1).normalized();
  m.setBad(m.keyframe(kfs[0]).map_points[24]);
  m.setBadKeyFrame(kfs[3]);
  m.setScaleFixed(true);
  m.bumpGeneration();
}

TEST(MapSerial, RoundTripKeepsEverything) {
  Map a(3);
  fill(a);
  core::BinaryWriter w;
  MapSerial::write(w, a);
  Map b(3);
  core::BinaryReader r(w.bytes().data(), w.size(), "test");
  MapSerial::read(r, b);
  EXPECT_TRUE(r.atEnd());
  EXPECT_EQ(MapSerial::difference(a, b), "");
  EXPECT_EQ(b.generation(), a.generation());
  EXPECT_TRUE(b.scaleFixed());
  EXPECT_EQ(b.database().inverted(), a.database().inverted());
  EXPECT_EQ(b.relocalisationCandidates(a.keyframe(makeId(3, 1)).bow), a.relocalisationCandidates(a.keyframe(makeId(3, 1)).bow));
  // Bytes again are the same bytes.
  core::BinaryWriter w2;
  MapSerial::write(w2, b);
  EXPECT_EQ(w2.bytes(), w.bytes());
  // New ids continue where the saved map stopped.
  EXPECT_EQ(b.addKeyFrame(test::frame(9, Eigen::Vector3d::Zero())), a.addKeyFrame(test::frame(9, Eigen::Vector3d::Zero())));
}

TEST(MapSerial, DifferenceNamesWhatDiffers) {
  Map a(0), b(0);
  fill(a);
  fill(b);
  EXPECT_EQ(MapSerial::difference(a, b), "");
  b.point(b.keyframe(makeId(0, 1)).map_points[3]).position.x() += 1e-9;
  EXPECT_NE(MapSerial::difference(a, b).find("position"), std::string::npos);
}

TEST(MapSerial, RefusesCorruptAndTruncatedBytes) {
  Map a(2);
  fill(a);
  core::BinaryWriter w;
  MapSerial::write(w, a);
  // Truncated anywhere: an error naming the byte offset, never a half-read map.
  for (size_t cut : {size_t{3}, w.size() / 3, w.size() / 2, w.size() - 1}) {
    Map b(2);
    core::BinaryReader r(w.bytes().data(), cut, "cut.orbismap");
    try {
      MapSerial::read(r, b);
      ADD_FAILURE() << "a map cut at " << cut << " bytes was read";
    } catch (const core::InputError& e) {
      EXPECT_NE(std::string(e.what()).find("cut.orbismap"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("at byte"), std::string::npos) << e.what();
    }
  }
  // Another map's id.
  Map other(5);
  core::BinaryReader r(w.bytes().data(), w.size(), "x");
  EXPECT_THROW(MapSerial::read(r, other), core::InputError);
  // A keyframe that refers to a map point the file does not hold (the first association).
  std::string bytes = w.bytes();
  const long pid = a.keyframe(makeId(2, 0)).map_points[10];  // local id 10: no keyframe shares it
  const long bogus = makeId(2, 987654);
  const std::string needle(reinterpret_cast<const char*>(&pid), 8);
  const auto at = bytes.find(needle);
  ASSERT_NE(at, std::string::npos);
  bytes.replace(at, 8, std::string(reinterpret_cast<const char*>(&bogus), 8));
  Map c(2);
  core::BinaryReader rc(bytes.data(), bytes.size(), "bad.orbismap");
  try {
    MapSerial::read(rc, c);
    ADD_FAILURE() << "a dangling point reference was accepted";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(bogus)), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace orbis::map
