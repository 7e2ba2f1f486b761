// Old CObservationGPS versions (5-9, written by MRPT 1.x) are read by Orbis's own reader
// (src/GpsCompat.h): MRPT 2.5's reads their Topcon PZS message into freed memory and keeps a
// default-valued copy. The objects here are written byte by byte as MRPT 1.x wrote them.
#include <gtest/gtest.h>

#include <mrpt/io/CFileGZInputStream.h>
#include <mrpt/io/CFileOutputStream.h>
#include <mrpt/obs/CObservationGPS.h>
#include <mrpt/poses/CPose3D.h>
#include <mrpt/serialization/CArchive.h>

#include <cstring>
#include <filesystem>

#include "../src/GpsCompat.h"
#include "TestUtil.h"
#include "orbis/io/Gps.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"

using namespace orbis;
namespace gnss = mrpt::obs::gnss;

namespace {

struct OldGps {
  uint8_t version = 8;
  double t = 1200000000.5;
  bool gga = false;
  double gga_lat = 36.7, gga_lon = -4.47, gga_alt = 40.5;
  bool pzs = true;
  double pzs_lat = 36.71458, pzs_lon = -4.47864, pzs_h = 51.25;
  uint8_t pzs_fix = 3, rtk_progress = 87;
  bool sats = false;
  std::string label = "GPS_PZS";
};

template <typename T>
void pod(mrpt::serialization::CArchive& out, T v) {
  out.WriteBufferFixEndianness(&v, 1);
}

/** One CObservationGPS object of `g.version`, in the layout of MRPT's pre-2.0 writer. */
void writeOld(mrpt::serialization::CArchive& out, const OldGps& g) {
  const char* name = "CObservationGPS";
  pod<uint8_t>(out, static_cast<uint8_t>(std::strlen(name) | 0x80));
  out.WriteBuffer(name, std::strlen(name));
  pod<uint8_t>(out, g.version);
  if (g.version >= 3) out << io::fromUnixSeconds(g.t);
  pod<bool>(out, g.gga);
  if (g.gga) {
    pod<uint8_t>(out, 10);
    pod<uint8_t>(out, 20);
    pod<double>(out, 30.25);
    pod<double>(out, g.gga_lat);
    pod<double>(out, g.gga_lon);
    pod<uint8_t>(out, 4);
    pod<double>(out, g.gga_alt);
    if (g.version >= 9) {
      pod<double>(out, 1.0);
      pod<double>(out, 2.0);
      pod<double>(out, 3.0);
    }
    pod<uint32_t>(out, 9);
    pod<bool>(out, true);
    pod<float>(out, 0.9f);
  }
  pod<bool>(out, false);  // no RMC
  if (g.version > 1) out << g.label;
  if (g.version >= 4) out << mrpt::poses::CPose3D(0.5, 0.25, 1.5, 0, 0, 0);
  if (g.version >= 5) {
    pod<bool>(out, g.pzs);
    if (g.pzs) {
      pod<double>(out, g.pzs_lat);
      pod<double>(out, g.pzs_lon);
      pod<double>(out, g.pzs_h);
      pod<double>(out, g.pzs_h + 1);
      pod<float>(out, 0.02f);
      pod<double>(out, 0.0);
      pod<uint8_t>(out, 7);
      pod<uint8_t>(out, g.pzs_fix);
      pod<uint8_t>(out, 80);
      pod<uint8_t>(out, 90);
      pod<uint8_t>(out, 0);
      if (g.version >= 6) {
        pod<bool>(out, true);
        for (double v : {1.0, 2.0, 3.0, 0.1, 0.2, 0.3}) pod<double>(out, v);
        pod<bool>(out, true);
        for (int i = 0; i < 16; ++i) pod<float>(out, i == 0 || i == 5 || i == 10 || i == 15 ? 0.01f : 0.0f);
        pod<bool>(out, false);
        for (int i = 0; i < 16; ++i) pod<float>(out, 0.0f);
        pod<bool>(out, true);
        pod<uint8_t>(out, 8);
        pod<uint8_t>(out, 5);
        if (g.version >= 8) pod<uint8_t>(out, g.rtk_progress);
      }
    }
  }
  if (g.version >= 7) {
    pod<bool>(out, g.sats);
    if (g.sats) {
      out << std::vector<uint8_t>{3, 14, 25};
      out << std::vector<int8_t>{10, 45, 80};
      out << std::vector<int16_t>{5, 180, 355};
    }
  }
  pod<uint8_t>(out, 0x88);  // MRPT's end-of-object flag
}

std::vector<mrpt::obs::CObservationGPS::Ptr> readAll(const std::string& path) {
  std::vector<mrpt::obs::CObservationGPS::Ptr> out;
  io::RawlogReader reader(path);
  io::RawlogItem item;
  while (reader.next(item))
    if (auto g = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(item.observation)) out.push_back(g);
  return out;
}

std::string writeLog(const test::TempDir& dir, const std::string& name, const std::vector<OldGps>& objects) {
  const std::string path = dir / name;
  mrpt::io::CFileOutputStream file(path);
  auto ar = mrpt::serialization::archiveFrom(file);
  for (const auto& g : objects) writeOld(ar, g);
  return path;
}

}  // namespace

TEST(GpsCompat, RawlogReaderInstallsTheSafeReader) {
  const test::TempDir tmp("gps_compat");
  io::registerMrptClasses();
  EXPECT_TRUE(io::detail::safeGpsReaderInstalled());
  // Something registering MRPT's own factory again is undone by the next reader.
  mrpt::rtti::registerClass(&mrpt::obs::CObservationGPS::GetRuntimeClassIdStatic());
  EXPECT_FALSE(io::detail::safeGpsReaderInstalled());
  const std::string path = writeLog(tmp, "reinstall.rawlog", {OldGps{}});
  ASSERT_EQ(readAll(path).size(), 1u);
  EXPECT_TRUE(io::detail::safeGpsReaderInstalled());
}

TEST(GpsCompat, Version8TopconPzsIsReadWithItsValues) {
  const test::TempDir tmp("gps_compat");
  OldGps g;
  g.sats = true;
  const auto obs = readAll(writeLog(tmp, "v8_pzs.rawlog", {g, g}));
  ASSERT_EQ(obs.size(), 2u);
  const auto& o = *obs[0];
  EXPECT_TRUE(IS_CLASS(o, mrpt::obs::CObservationGPS));
  EXPECT_EQ(o.sensorLabel, "GPS_PZS");
  EXPECT_NEAR(o.sensorPose.z(), 1.5, 1e-12);
  EXPECT_NEAR(io::toUnixSeconds(o.timestamp), g.t, 1e-6);
  ASSERT_TRUE(o.hasMsgClass<gnss::Message_TOPCON_PZS>());
  const auto& p = o.getMsgByClass<gnss::Message_TOPCON_PZS>();
  // MRPT 2.5's own reader leaves these at 0 (it read them into the freed original).
  EXPECT_DOUBLE_EQ(p.latitude_degrees, g.pzs_lat);
  EXPECT_DOUBLE_EQ(p.longitude_degrees, g.pzs_lon);
  EXPECT_DOUBLE_EQ(p.height_meters, g.pzs_h);
  EXPECT_EQ(p.Fix, g.pzs_fix);
  EXPECT_EQ(p.stats_rtk_fix_progress, g.rtk_progress);
  EXPECT_TRUE(p.hasPosCov);
  EXPECT_FLOAT_EQ(p.pos_covariance(1, 1), 0.01f);
  EXPECT_DOUBLE_EQ(p.cartesian_vz, 0.3);
  ASSERT_TRUE(o.hasMsgClass<gnss::Message_TOPCON_SATS>());
  const auto& s = o.getMsgByClass<gnss::Message_TOPCON_SATS>();
  EXPECT_EQ(s.USIs, (std::vector<uint8_t>{3, 14, 25}));
  EXPECT_EQ(s.AZs, (std::vector<int16_t>{5, 180, 355}));
  const auto fix = io::extractGpsFix(o);
  ASSERT_TRUE(fix.has_value());
  EXPECT_EQ(fix->message, "PZS");
  EXPECT_DOUBLE_EQ(fix->latitude_deg, g.pzs_lat);
  EXPECT_DOUBLE_EQ(fix->longitude_deg, g.pzs_lon);
}

TEST(GpsCompat, EveryOldVersionWithAndWithoutMessages) {
  const test::TempDir tmp("gps_compat");
  std::vector<OldGps> all;
  for (uint8_t v = 1; v <= 9; ++v)
    for (bool gga : {false, true}) {
      OldGps g;
      g.version = v;
      g.gga = gga;
      g.pzs = v >= 5 && !gga;
      g.label = "GPS_v" + std::to_string(v);
      all.push_back(g);
    }
  const auto obs = readAll(writeLog(tmp, "all_versions.rawlog", all));
  ASSERT_EQ(obs.size(), all.size());
  for (size_t i = 0; i < all.size(); ++i) {
    SCOPED_TRACE("version " + std::to_string(all[i].version) + (all[i].gga ? " GGA" : ""));
    const auto& o = *obs[i];
    EXPECT_EQ(o.sensorLabel, all[i].version > 1 ? all[i].label : "");
    if (all[i].version >= 3) {
      EXPECT_NEAR(io::toUnixSeconds(o.timestamp), all[i].t, 1e-6);
    }
    EXPECT_EQ(o.hasMsgClass<gnss::Message_NMEA_GGA>(), all[i].gga);
    EXPECT_EQ(o.hasMsgClass<gnss::Message_TOPCON_PZS>(), all[i].pzs);
    EXPECT_EQ(o.hasMsgClass<gnss::Message_TOPCON_SATS>(), all[i].version >= 7);
    const auto fix = io::extractGpsFix(o);
    ASSERT_EQ(fix.has_value(), all[i].gga || all[i].pzs);
    if (all[i].gga) {
      EXPECT_EQ(fix->message, "GGA");
      EXPECT_DOUBLE_EQ(fix->latitude_deg, all[i].gga_lat);
      EXPECT_DOUBLE_EQ(fix->altitude_m, all[i].gga_alt);
    } else if (all[i].pzs) {
      EXPECT_DOUBLE_EQ(fix->latitude_deg, all[i].pzs_lat);
    }
  }
}

TEST(GpsCompat, WrittenBackAsTheCurrentVersionAndReadAgain) {
  const test::TempDir tmp("gps_compat");
  const auto obs = readAll(writeLog(tmp, "v8_for_rewrite.rawlog", {OldGps{}}));
  ASSERT_EQ(obs.size(), 1u);
  const std::string path = tmp / "rewritten.rawlog";
  {
    io::RawlogWriter w(path, 0);
    w.write(*obs[0]);
    w.close();
  }
  const auto again = readAll(path);
  ASSERT_EQ(again.size(), 1u);
  const auto& p = again[0]->getMsgByClass<gnss::Message_TOPCON_PZS>();
  EXPECT_DOUBLE_EQ(p.latitude_degrees, OldGps{}.pzs_lat);
  EXPECT_EQ(again[0]->sensorLabel, "GPS_PZS");
}

TEST(GpsCompat, ATruncatedOldObjectIsACleanError) {
  const test::TempDir tmp("gps_compat");
  const std::string path = writeLog(tmp, "v8_truncated.rawlog", {OldGps{}, OldGps{}});
  const auto size = std::filesystem::file_size(path);
  std::filesystem::resize_file(path, size - 40);
  io::RawlogReader reader(path);
  io::RawlogItem item;
  size_t n = 0;
  try {
    while (reader.next(item)) ++n;
    FAIL() << "no error";
  } catch (const io::RawlogError& e) {
    EXPECT_EQ(e.objectIndex(), 1u) << e.what();
  }
  EXPECT_EQ(n, 1u);
}

TEST(GpsCompat, AgreesWithMrptsReaderOnARealVersion8Log) {
  // The shared Malaga RTK log holds 691 version-8 objects with GGA and without PZS, a path on
  // which MRPT 2.5's reader is sound: both readers must give the same observations.
  const std::filesystem::path log = std::filesystem::path(ORBIS_DATASETS_DIR) / "mrpt_rawlogs/test_rtk_path.rawlog";
  if (!std::filesystem::exists(log)) {
    std::fprintf(stderr, "\n*** SKIPPING: dataset %s not found (../shared/datasets is absent) ***\n\n",
                 log.string().c_str());
    GTEST_SKIP() << "dataset not found: " << log;
  }
  const auto ours = readAll(log.string());
  mrpt::rtti::registerClass(&mrpt::obs::CObservationGPS::GetRuntimeClassIdStatic());
  ASSERT_FALSE(io::detail::safeGpsReaderInstalled());
  std::vector<mrpt::obs::CObservationGPS::Ptr> mrpts;
  {
    mrpt::io::CFileGZInputStream file(log.string());
    auto ar = mrpt::serialization::archiveFrom(file);
    for (;;) {
      mrpt::serialization::CSerializable::Ptr o;
      try {
        o = ar.ReadObject();
      } catch (const mrpt::serialization::CExceptionEOF&) {
        break;
      }
      if (auto g = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(o)) mrpts.push_back(g);
    }
  }
  io::detail::installSafeGpsReader();
  ASSERT_EQ(ours.size(), 691u);
  ASSERT_EQ(mrpts.size(), ours.size());
  for (size_t i = 0; i < ours.size(); ++i) {
    SCOPED_TRACE("GPS object " + std::to_string(i));
    EXPECT_EQ(ours[i]->sensorLabel, mrpts[i]->sensorLabel);
    EXPECT_EQ(ours[i]->timestamp, mrpts[i]->timestamp);
    EXPECT_EQ(ours[i]->originalReceivedTimestamp, mrpts[i]->originalReceivedTimestamp);
    EXPECT_EQ(ours[i]->sensorPose, mrpts[i]->sensorPose);
    ASSERT_EQ(ours[i]->messages.size(), mrpts[i]->messages.size());
    const auto a = io::extractGpsFix(*ours[i]);
    const auto b = io::extractGpsFix(*mrpts[i]);
    ASSERT_EQ(a.has_value(), b.has_value());
    if (!a) continue;
    EXPECT_EQ(a->message, b->message);
    EXPECT_EQ(a->latitude_deg, b->latitude_deg);
    EXPECT_EQ(a->longitude_deg, b->longitude_deg);
    EXPECT_EQ(a->altitude_m, b->altitude_m);
    EXPECT_EQ(a->fix_quality, b->fix_quality);
    if (ours[i]->hasMsgClass<gnss::Message_NMEA_GGA>()) {
      const auto& x = ours[i]->getMsgByClass<gnss::Message_NMEA_GGA>().fields;
      const auto& y = mrpts[i]->getMsgByClass<gnss::Message_NMEA_GGA>().fields;
      // MRPT's message structs are packed: compare copies (a reference to a member may be
      // misaligned, which UBSan reports).
      EXPECT_EQ(static_cast<double>(x.UTCTime.sec), static_cast<double>(y.UTCTime.sec));
      EXPECT_EQ(static_cast<uint32_t>(x.satellitesUsed), static_cast<uint32_t>(y.satellitesUsed));
      EXPECT_EQ(static_cast<float>(x.HDOP), static_cast<float>(y.HDOP));
    }
  }
}
