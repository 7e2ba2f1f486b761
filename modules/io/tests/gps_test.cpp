#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>

#include "TestUtil.h"
#include "orbis/io/GeoWriters.h"
#include "orbis/io/Gps.h"
#include "orbis/io/LocalFrame.h"

using namespace orbis::io;

TEST(Gps, GgaRmcBestposRoundTrip) {
  GpsFix f;
  f.time_s = 1700000000.4;
  f.latitude_deg = 36.7213;
  f.longitude_deg = -4.4214;
  f.altitude_m = 20.5;
  f.fix_quality = kFixRtkFloat;
  f.hdop = 0.9;
  f.satellites = 11;
  f.sigma_east_m = 0.3;
  f.sigma_north_m = 0.4;
  auto obs = makeGpsObservation(f, "GPS");
  EXPECT_TRUE(obs->hasMsgClass<mrpt::obs::gnss::Message_NMEA_GGA>());
  EXPECT_TRUE(obs->hasMsgClass<mrpt::obs::gnss::Message_NMEA_RMC>());
  EXPECT_TRUE(obs->hasMsgClass<mrpt::obs::gnss::Message_NV_OEM6_BESTPOS>());
  const auto back = extractGpsFix(*obs);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->message, "GGA");
  EXPECT_DOUBLE_EQ(back->latitude_deg, f.latitude_deg);
  EXPECT_DOUBLE_EQ(back->longitude_deg, f.longitude_deg);
  EXPECT_DOUBLE_EQ(back->altitude_m, f.altitude_m);
  EXPECT_EQ(back->fix_quality, kFixRtkFloat);
  EXPECT_NEAR(back->hdop, 0.9, 1e-6);
  EXPECT_EQ(back->satellites, 11);
  EXPECT_NEAR(back->sigma_east_m, 0.3, 1e-6);
  EXPECT_NEAR(back->sigma_north_m, 0.4, 1e-6);
  EXPECT_NEAR(back->time_s, f.time_s, 1e-6);
}

TEST(Gps, BestposAloneMapsPositionType) {
  mrpt::obs::CObservationGPS obs;
  mrpt::obs::gnss::Message_NV_OEM6_BESTPOS b;
  b.fields.lat = 40;
  b.fields.lon = 3;
  b.fields.hgt = 600;
  b.fields.solution_stat = mrpt::obs::gnss::nv_oem6_solution_status::SOL_COMPUTED;
  b.fields.position_type = mrpt::obs::gnss::nv_oem6_position_type::NARROW_INT;
  obs.setMsg(b);
  auto f = extractGpsFix(obs);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->message, "BESTPOS");
  EXPECT_EQ(f->fix_quality, kFixRtkFixed);
  b.fields.solution_stat = mrpt::obs::gnss::nv_oem6_solution_status::INSUFFICIENT_OBS;
  obs.setMsg(b);
  EXPECT_EQ(extractGpsFix(obs)->fix_quality, kFixInvalid);
}

TEST(Gps, NoPositionMessage) {
  mrpt::obs::CObservationGPS obs;
  EXPECT_FALSE(extractGpsFix(obs));
}

TEST(LocalFrame, ForwardReverseIsExact) {
  LocalEnuFrame f(36.7213, -4.4214, 20.0);
  const Eigen::Vector3d enu(1234.5, -678.9, 12.3);
  const Eigen::Vector3d geo = f.toGeodetic(enu);
  EXPECT_LT((f.toEnu(geo.x(), geo.y(), geo.z()) - enu).norm(), 1e-8);
  // 1 degree of latitude at 36.7 deg is about 110.9 km.
  EXPECT_NEAR(f.toEnu(37.7213, -4.4214, 20.0).y(), 110950, 200);
}

TEST(GeoWriters, KmlHasATimedTrackAndGeoJsonIsValidJson) {
  using namespace orbis;
  test::TempDir d("geo_writers");
  std::vector<io::GeoPoint> pts(3);
  for (int i = 0; i < 3; ++i) {
    pts[i].time_s = 1700000000.25 + i;
    pts[i].latitude_deg = 36.7 + 1e-5 * i;
    pts[i].longitude_deg = -4.4;
    pts[i].altitude_m = 20;
  }
  io::writeKml(d / "t.kml", "a \"name\" <&>", pts);
  io::writeGeoJson(d / "t.geojson", "a \"name\" <&>", pts);
  std::ifstream kin(d / "t.kml");
  const std::string kml((std::istreambuf_iterator<char>(kin)), std::istreambuf_iterator<char>());
  EXPECT_NE(kml.find("<when>2023-11-14T22:13:20.250Z</when>"), std::string::npos) << kml;
  EXPECT_NE(kml.find("<gx:coord>-4.400000000 36.700020000 20.000</gx:coord>"), std::string::npos) << kml;
  EXPECT_NE(kml.find("a &quot;name&quot; &lt;&amp;&gt;"), std::string::npos);
  const auto j = nlohmann::json::parse(std::ifstream(d / "t.geojson"));
  EXPECT_EQ(j["type"], "FeatureCollection");
  const auto& f = j["features"].at(0);
  EXPECT_EQ(f["properties"]["name"], "a \"name\" <&>");
  EXPECT_EQ(f["geometry"]["type"], "LineString");
  ASSERT_EQ(f["geometry"]["coordinates"].size(), 3u);
  EXPECT_DOUBLE_EQ(f["geometry"]["coordinates"][2][1].get<double>(), 36.70002);
  EXPECT_DOUBLE_EQ(f["properties"]["times_s"][1].get<double>(), 1700000001.25);
}
