// Importers on tiny synthetic folders made here (the real dataset folders are tested in tests/).
#include <gtest/gtest.h>

#include <fstream>

#include "TestUtil.h"
#include "orbis/core/Error.h"
#include "orbis/io/Gps.h"
#include "orbis/io/Importers.h"
#include "orbis/io/Rawlog.h"

using namespace orbis;

TEST(ImportCsv, GpsAndImuMergedInTimeOrder) {
  test::TempDir d("import_csv");
  std::ofstream(d / "gps.csv") << "time_s,latitude_deg,longitude_deg,altitude_m,fix_quality,hdop\n"
                                  "10.0,36.7,-4.4,20,1,0.9\n10.5,nan,nan,nan,0,99\n11.0,36.70001,-4.4,20,4,0.7\n";
  std::ofstream(d / "imu.csv") << "time_s,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2\n"
                                  "10.2,0,0,0.1,0,0,9.8\n10.7,0,0,0.1,0,0,9.8\n";
  const auto r = io::importCsv({d / "gps.csv", d / "imu.csv"}, d / "out.rawlog", io::ImportParams{});
  EXPECT_EQ(r.count_by_label.at("GPS"), 3u);
  EXPECT_EQ(r.count_by_label.at("IMU"), 2u);
  EXPECT_DOUBLE_EQ(r.first_time_s, 10.0);
  EXPECT_DOUBLE_EQ(r.last_time_s, 11.0);
  io::RawlogReader reader(d / "out.rawlog");
  io::RawlogItem item;
  std::vector<std::string> order;
  while (reader.next(item)) order.push_back(item.observation->sensorLabel);
  EXPECT_EQ(order, (std::vector<std::string>{"GPS", "IMU", "GPS", "IMU", "GPS"}));
}

TEST(ImportCsv, ZeroZeroRowsAreFixesWithoutPosition) {
  test::TempDir d("import_csv_zero");
  std::ofstream(d / "gps.csv") << "time_s,latitude_deg,longitude_deg,altitude_m,fix_quality\n"
                                  "10.0,36.7,-4.4,20,1\n10.5,0,0,0,1\n11.0,0.0,-4.4,20,1\n";
  const auto r = io::importCsv({d / "gps.csv"}, d / "out.rawlog", io::ImportParams{});
  EXPECT_EQ(r.count_by_label.at("GPS"), 3u);
  io::RawlogReader reader(d / "out.rawlog");
  io::RawlogItem item;
  std::vector<int> quality;
  while (reader.next(item))
    if (auto g = std::dynamic_pointer_cast<mrpt::obs::CObservationGPS>(item.observation)) quality.push_back(io::extractGpsFix(*g)->fix_quality);
  // 0/0 is "no position"; a point on the equator (latitude 0 alone) is a place.
  EXPECT_EQ(quality, (std::vector<int>{1, 0, 1}));
}

TEST(ImportCsv, ErrorsNameFileAndLine) {
  test::TempDir d("import_csv_bad");
  std::ofstream(d / "bad.csv") << "time_s,latitude_deg,longitude_deg\n1,36.7,-4.4\n2,36.7,oops\n";
  try {
    io::importCsv({d / "bad.csv"}, d / "o.rawlog", io::ImportParams{});
    FAIL();
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv:3"), std::string::npos) << e.what();
  }
  std::ofstream(d / "typo.csv") << "time_s,latitude_deg,longitud_deg\n";
  try {
    io::importCsv({d / "typo.csv"}, d / "o.rawlog", io::ImportParams{});
    FAIL();
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("typo.csv:1"), std::string::npos) << e.what();
  }
  std::ofstream(d / "order.csv") << "time_s,latitude_deg,longitude_deg\n2,36.7,-4.4\n1,36.7,-4.4\n";
  EXPECT_THROW(io::importCsv({d / "order.csv"}, d / "o.rawlog", io::ImportParams{}), core::InputError);
  EXPECT_THROW(io::importCsv({d / "none.csv"}, d / "o.rawlog", io::ImportParams{}), core::InputError);
}

TEST(ImportKitti, MissingFoldersAreClearErrors) {
  test::TempDir d("import_kitti_bad");
  try {
    io::importKitti(d.path.string(), d / "o.rawlog", "", io::ImportParams{});
    FAIL();
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("image_0"), std::string::npos) << e.what();
  }
  EXPECT_THROW(io::importEuroc(d / "nothing", d / "o.rawlog", "", "camera", io::ImportParams{}),
               core::InputError);
  EXPECT_THROW(io::importKittiOxts(d.path.string(), d / "o.rawlog", "", io::ImportParams{}),
               core::InputError);
  EXPECT_THROW(io::importImages(d.path.string(), d / "o.rawlog", io::ImportParams{}), core::InputError);
}
