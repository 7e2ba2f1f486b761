#include <gtest/gtest.h>

#include <mrpt/io/CFileOutputStream.h>
#include <mrpt/obs/CActionCollection.h>
#include <mrpt/serialization/CArchive.h>
#include <mrpt/obs/CActionRobotMovement2D.h>
#include <mrpt/obs/CObservationComment.h>
#include <mrpt/obs/CObservationIMU.h>
#include <mrpt/obs/CObservationOdometry.h>
#include <mrpt/obs/CSensoryFrame.h>

#include <opencv2/imgcodecs.hpp>

#include <sys/resource.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "TestUtil.h"
#include "orbis/io/AllocationBudget.h"
#include "orbis/io/Gps.h"
#include "orbis/io/Rawlog.h"
#include "orbis/io/Time.h"

using namespace orbis;

namespace {
void writeImuLog(const std::string& path, int n, int compression = 1) {
  io::RawlogWriter w(path, compression);
  for (int i = 0; i < n; ++i) {
    mrpt::obs::CObservationIMU imu;
    imu.sensorLabel = "IMU";
    imu.timestamp = io::fromUnixSeconds(100.0 + 0.01 * i);
    imu.set(mrpt::obs::IMU_Z_ACC, 9.81);
    w.write(imu);
  }
  w.close();
}
size_t countAll(const std::string& path) {
  io::RawlogReader r(path);
  io::RawlogItem item;
  size_t n = 0;
  while (r.next(item)) ++n;
  return n;
}
}  // namespace

TEST(Rawlog, WriteReadObservationsOnly) {
  test::TempDir d("rawlog_rw");
  writeImuLog(d / "a.rawlog", 50);
  io::RawlogReader r(d / "a.rawlog");
  io::RawlogItem item;
  size_t n = 0;
  while (r.next(item)) {
    ASSERT_TRUE(item.observation);
    EXPECT_EQ(item.object_index, n);
    EXPECT_EQ(item.observation->sensorLabel, "IMU");
    ++n;
  }
  EXPECT_EQ(n, 50u);
  EXPECT_EQ(r.format(), io::RawlogFormat::ObservationsOnly);
  EXPECT_TRUE(r.compressed());
}

TEST(Rawlog, PlainUncompressedFilesAreRead) {
  test::TempDir d("rawlog_plain");
  writeImuLog(d / "plain.rawlog", 20, 0);
  EXPECT_EQ(countAll(d / "plain.rawlog"), 20u);
}

TEST(Rawlog, ActionSensoryFrameFormat) {
  test::TempDir d("rawlog_sf");
  {
    io::RawlogWriter w(d / "sf.rawlog");
    for (int i = 0; i < 3; ++i) {
      mrpt::obs::CActionCollection acts;
      mrpt::obs::CActionRobotMovement2D mov;
      mov.timestamp = io::fromUnixSeconds(10.0 + i);
      mrpt::obs::CActionRobotMovement2D::TMotionModelOptions opts;
      mov.computeFromOdometry(mrpt::poses::CPose2D(0.1, 0, 0), opts);
      acts.insert(mov);
      w.write(acts);
      mrpt::obs::CSensoryFrame sf;
      auto odo = mrpt::obs::CObservationOdometry::Create();
      odo->sensorLabel = "ODO";
      odo->timestamp = io::fromUnixSeconds(10.0 + i);
      auto imu = mrpt::obs::CObservationIMU::Create();
      imu->sensorLabel = "IMU";
      imu->timestamp = io::fromUnixSeconds(10.0 + i);
      sf.insert(odo);
      sf.insert(imu);
      w.write(sf);
    }
  }
  io::RawlogReader r(d / "sf.rawlog");
  io::RawlogItem item;
  size_t actions = 0, observations = 0;
  while (r.next(item)) {
    if (item.action) ++actions;
    if (item.observation) ++observations;
  }
  EXPECT_EQ(actions, 3u);
  EXPECT_EQ(observations, 6u);
  EXPECT_EQ(r.format(), io::RawlogFormat::ActionSensoryFrame);
}

TEST(Rawlog, TruncatedLogKeepsEarlierObservationsAndNamesOffset) {
  test::TempDir d("rawlog_trunc");
  writeImuLog(d / "full.rawlog", 40, 0);
  const auto size = std::filesystem::file_size(d / "full.rawlog");
  std::filesystem::copy_file(d / "full.rawlog", d / "cut.rawlog");
  std::filesystem::resize_file(d / "cut.rawlog", size * 3 / 4);
  io::RawlogReader r(d / "cut.rawlog");
  io::RawlogItem item;
  size_t n = 0;
  try {
    while (r.next(item)) ++n;
    FAIL() << "no error for a truncated log";
  } catch (const io::RawlogError& e) {
    EXPECT_GT(n, 20u);
    EXPECT_LT(n, 40u);
    EXPECT_EQ(e.objectIndex(), n);
    EXPECT_GT(e.byteOffset(), 0u);
    const std::string m = e.what();
    EXPECT_NE(m.find("cut.rawlog"), std::string::npos) << m;
    EXPECT_NE(m.find("byte offset"), std::string::npos) << m;
  }
  EXPECT_FALSE(r.next(item));  // finished after the error
}

TEST(Rawlog, GarbageIsAnErrorNotACrash) {
  test::TempDir d("rawlog_garbage");
  {
    std::ofstream f(d / "junk.rawlog", std::ios::binary);
    for (int i = 0; i < 4096; ++i) f.put(static_cast<char>((i * 7919) & 0xff));
  }
  io::RawlogReader r(d / "junk.rawlog");
  io::RawlogItem item;
  EXPECT_THROW(while (r.next(item)) {}, io::RawlogError);
  EXPECT_THROW(io::RawlogReader(d / "missing.rawlog"), core::InputError);
  EXPECT_THROW(io::RawlogReader(d.path.string()), core::InputError);  // a folder
}

TEST(Rawlog, EmptyFileHasNoObservations) {
  test::TempDir d("rawlog_empty");
  std::ofstream(d / "empty.rawlog").close();
  EXPECT_EQ(countAll(d / "empty.rawlog"), 0u);
}

#include <mrpt/maps/CSimplePointsMap.h>
#include <mrpt/obs/CObservation2DRangeScan.h>
#include <mrpt/obs/CObservation3DRangeScan.h>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationPointCloud.h>
#include <mrpt/obs/CObservationStereoImages.h>
#include <mrpt/obs/CObservationVelodyneScan.h>

#include "orbis/io/Sensors.h"

TEST(Rawlog, EverySupportedClassRoundTripsWithItsRole) {
  test::TempDir d("rawlog_classes");
  std::vector<mrpt::obs::CObservation::Ptr> obs;
  auto add = [&](mrpt::obs::CObservation::Ptr o, const char* label) {
    o->sensorLabel = label;
    o->timestamp = io::fromUnixSeconds(50.0 + obs.size());
    obs.push_back(o);
  };
  add(mrpt::obs::CObservationStereoImages::Create(), "STEREO");
  add(mrpt::obs::CObservationImage::Create(), "CAM");
  add(mrpt::obs::CObservationIMU::Create(), "IMU");
  io::GpsFix fix;
  fix.latitude_deg = 36.7;
  fix.longitude_deg = -4.4;
  fix.fix_quality = io::kFixGps;
  add(io::makeGpsObservation(fix, "GPS"), "GPS");
  auto cloud = mrpt::obs::CObservationPointCloud::Create();
  auto points = mrpt::maps::CSimplePointsMap::Create();
  points->insertPoint(1, 2, 3);
  cloud->pointcloud = points;
  add(cloud, "LIDAR3D");
  add(mrpt::obs::CObservationVelodyneScan::Create(), "VELODYNE");
  add(mrpt::obs::CObservation3DRangeScan::Create(), "RGBD");
  add(mrpt::obs::CObservation2DRangeScan::Create(), "LASER");
  add(mrpt::obs::CObservationOdometry::Create(), "ODOM");
  {
    io::RawlogWriter w(d / "all.rawlog");
    for (const auto& o : obs) w.write(*o);
  }
  io::RawlogReader r(d / "all.rawlog");
  io::RawlogItem item;
  std::vector<std::string> classes, roles;
  while (r.next(item)) {
    classes.push_back(item.observation->GetRuntimeClass()->className);
    roles.push_back(io::roleOfClass(classes.back()));
  }
  ASSERT_EQ(classes.size(), obs.size());
  EXPECT_EQ(classes[4], "mrpt::obs::CObservationPointCloud");
  EXPECT_EQ(roles, (std::vector<std::string>{"stereo", "camera", "imu", "gps", "lidar", "lidar",
                                             "lidar", "lidar", "odometry"}));
}

TEST(Rawlog, ADeclaredLengthBeyondTheFileFailsBeforeItIsAllocated) {
  if (!io::AllocationBudget::enforced()) GTEST_SKIP() << "allocation budget off in this build (sanitizer)";
  test::TempDir d("rawlog_length");
  const std::string marker = "orbis-comment-text";
  {
    mrpt::io::CFileOutputStream f(d / "c.rawlog");  // plain, not gzip: the bytes can be edited
    auto archive = mrpt::serialization::archiveFrom(f);
    mrpt::obs::CObservationComment c;
    c.sensorLabel = "NOTE";
    c.text = marker;
    archive.WriteObject(&c);
  }
  std::string bytes;
  {
    std::ifstream in(d / "c.rawlog", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  ASSERT_FALSE(bytes.size() >= 2 && static_cast<unsigned char>(bytes[0]) == 0x1f) << "expected a plain file";
  const size_t at = bytes.find(marker);
  ASSERT_NE(at, std::string::npos);
  ASSERT_GE(at, 4u);
  // The string's uint32 length (little endian) just before it: 2 GiB declared in a file of bytes.
  const uint32_t huge = 0x7ffffff0u;
  std::memcpy(&bytes[at - 4], &huge, 4);
  std::ofstream(d / "bad.rawlog", std::ios::binary) << bytes;
  rusage before{};
  getrusage(RUSAGE_SELF, &before);
  io::RawlogReader r(d / "bad.rawlog");
  io::RawlogItem item;
  try {
    while (r.next(item)) {
    }
    FAIL() << "no error";
  } catch (const io::RawlogError& e) {
    EXPECT_NE(std::string(e.what()).find("corrupt rawlog at object #0"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("more memory than the rest of the file can hold"), std::string::npos) << e.what();
  }
  rusage after{};
  getrusage(RUSAGE_SELF, &after);
  EXPECT_LT(after.ru_maxrss - before.ru_maxrss, 100 * 1024) << "KB more at peak";  // not 2 GiB
}

#include "orbis/io/InterleavedRawlog.h"

namespace {
/** A log of `n` images (external files in its own <stem>_Images/) every `dt_s` from `t0_s`. */
void writeImageLog(const std::string& path, const std::string& label, int n, double t0_s, double dt_s) {
  io::RawlogWriter w(path, 0);
  const std::string dir = w.imagesDir();
  for (int i = 0; i < n; ++i) {
    const std::string name = label + "_" + std::to_string(i) + ".png";
    cv::imwrite(dir + "/" + name, cv::Mat(8, 8, CV_8UC1, cv::Scalar(10 * i)));
    mrpt::obs::CObservationImage obs;
    obs.sensorLabel = label;
    obs.timestamp = io::fromUnixSeconds(t0_s + dt_s * i);
    obs.image.setExternalStorage(name);
    w.write(obs);
  }
  w.close();
}
}  // namespace

TEST(InterleavedRawlog, LogsComeOutInTimeOrderWithTheirOwnImages) {
  test::TempDir d("interleaved");
  std::filesystem::create_directories(d.path / "a");
  std::filesystem::create_directories(d.path / "b");
  writeImageLog(d / "a/a.rawlog", "CAM_A", 10, 100.0, 1.0);   // 100, 101, ... 109
  writeImageLog(d / "b/b.rawlog", "CAM_B", 10, 100.5, 1.0);   // 100.5, 101.5, ...
  writeImuLog(d / "imu.rawlog", 5);                           // 100.00 .. 100.04
  io::InterleavedRawlogReader r({d / "a/a.rawlog", d / "b/b.rawlog", d / "imu.rawlog"});
  ASSERT_EQ(r.logs(), 3u);
  size_t log = 0, n = 0;
  io::RawlogItem item;
  double last = -1;
  std::vector<size_t> per_log(3, 0);
  while (r.next(log, item)) {
    ASSERT_TRUE(item.observation);
    const double t = io::toUnixSeconds(item.observation->timestamp);
    EXPECT_GE(t, last) << n;
    last = t;
    ++per_log[log];
    ++n;
    if (log == 0) EXPECT_EQ(item.observation->sensorLabel, "CAM_A");
    if (log == 1) EXPECT_EQ(item.observation->sensorLabel, "CAM_B");
    if (auto im = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(item.observation)) {
      // Absolute, in its own log's image folder: it loads whatever MRPT's process-wide base is.
      const std::filesystem::path p(im->image.getExternalStorageFile());
      EXPECT_TRUE(p.is_absolute()) << p;
      EXPECT_TRUE(std::filesystem::exists(p)) << p;
      EXPECT_NE(p.string().find(log == 0 ? "a_Images" : "b_Images"), std::string::npos) << p;
      mrpt::img::CImage::setImagesPathBase("/nonexistent");
      EXPECT_EQ(im->image.getWidth(), 8u);
    }
  }
  EXPECT_EQ(n, 25u);
  EXPECT_EQ(per_log, (std::vector<size_t>{10, 10, 5}));
}

TEST(InterleavedRawlog, ACorruptLogFailsAtItsPlaceInTimeAfterEveryEarlierItem) {
  test::TempDir d("interleaved_cut");
  writeImuLog(d / "full.rawlog", 40, 0);  // 100.00 .. 100.39
  std::filesystem::copy_file(d / "full.rawlog", d / "cut.rawlog");
  std::filesystem::resize_file(d / "cut.rawlog", std::filesystem::file_size(d / "full.rawlog") / 2);
  std::filesystem::create_directories(d.path / "a");
  writeImageLog(d / "a/a.rawlog", "CAM", 3, 99.0, 10.0);  // 99, 109, 119: the last two after the cut
  io::InterleavedRawlogReader r({d / "cut.rawlog", d / "a/a.rawlog"});
  size_t log = 0, from_cut = 0, from_a = 0;
  io::RawlogItem item;
  try {
    while (r.next(log, item)) ++(log == 0 ? from_cut : from_a);
    FAIL() << "no error for the truncated log";
  } catch (const io::RawlogError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.rawlog"), std::string::npos) << e.what();
  }
  EXPECT_GT(from_cut, 10u);
  EXPECT_LT(from_cut, 40u);
  EXPECT_EQ(from_a, 1u);  // the image at 99 s came first; the others are later than the cut
  // The other log goes on after the error.
  while (r.next(log, item)) {
    EXPECT_EQ(log, 1u);
    ++from_a;
  }
  EXPECT_EQ(from_a, 3u);
}

TEST(Rawlog, ExternalImagesMadeAbsoluteAgainstTheirOwnLogEvenFromARelativePath) {
  // Two logs in two folders, opened by relative paths: each item's image names resolve in its
  // own log's <stem>_Images folder, whatever MRPT's process-wide image folder says.
  orbis::test::TempDir d("absolute_images");
  for (const char* log : {"a", "b"}) {
    std::filesystem::create_directories(d.path / log / (std::string(log) + "_Images"));
    io::RawlogWriter w((d.path / log / (std::string(log) + ".rawlog")).string());
    mrpt::obs::CObservationImage obs;
    obs.sensorLabel = "CAM";
    obs.timestamp = io::fromUnixSeconds(1.0);
    obs.image.setExternalStorage("000000.png");
    w.write(obs);
    w.close();
  }
  const auto cwd = std::filesystem::current_path();
  std::filesystem::current_path(d.path);
  struct Back {
    std::filesystem::path p;
    ~Back() { std::filesystem::current_path(p); }
  } back{cwd};
  io::RawlogReader a("a/a.rawlog"), b("b/b.rawlog");  // b's folder is MRPT's now
  io::RawlogItem item;
  ASSERT_TRUE(a.next(item));
  io::absolutiseImages(item, a.imagesDir());
  const auto obs = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(item.observation);
  ASSERT_TRUE(obs);
  const std::filesystem::path file = obs->image.getExternalStorageFile();
  EXPECT_TRUE(file.is_absolute()) << file;
  EXPECT_EQ(file, (d.path / "a" / "a_Images" / "000000.png").lexically_normal());
  EXPECT_EQ(obs->image.getExternalStorageFileAbsolutePath(), file.string());
}
