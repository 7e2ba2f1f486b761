// `cmake --install` gives a relocatable program: the installed orbis finds its configs,
// vocabulary and sample scenarios beside itself, nothing of the source or build tree.
#include "Harness.h"
#include "orbis/io/AllocationBudget.h"

using namespace orbis;
namespace fs = std::filesystem;

TEST(Install, TheInstalledProgramRunsFromItsOwnDataFolder) {
  if (!test::haveTool("cmake")) {
    std::fprintf(stderr, "\n*** SKIPPING: cmake not found ***\n\n");
    GTEST_SKIP() << "cmake not found";
  }
  test::TempDir d("install");
  const fs::path prefix = d.path / "usr";
  const auto inst = test::run("cmake --install " + test::quote(ORBIS_BINARY_DIR) + " --prefix " + test::quote(prefix.string()));
  ASSERT_EQ(inst.rc, 0) << inst.output;
  const fs::path data = prefix / "share/orbis";
  for (const char* f : {"bin/orbis", "share/orbis/vocab/orbis_k10l4.voc", "share/orbis/config/sim_car_stereo.ini",
                        "share/orbis/config/defaults.ini", "share/orbis/grabber/stereo_camera.ini", "share/orbis/rawlogs/car_stereo_gps.ini",
                        "share/orbis/rawlogs/sample_gps_imu.rawlog", "share/doc/orbis/README.md", "share/doc/orbis/reliability.md"})
    EXPECT_TRUE(fs::is_regular_file(prefix / f)) << f;
  // Moved after installing (a relocated package): still found relative to the program.
  const fs::path moved = d.path / "opt";
  fs::rename(prefix, moved);
  const std::string orbis = "env -u ORBIS_DATA_DIR " + (moved / "bin/orbis").string();
  const auto sim = test::run(orbis + " simulate -q -c " + (moved / "share/orbis/rawlogs/car_stereo_gps.ini").string() +
                             " --set sim.duration_s=2 -o " + d / "car.rawlog");
  ASSERT_EQ(sim.rc, 0) << sim.output;
  const auto r = test::run(orbis + " run -q -c " + (moved / "share/orbis/config/sim_car_stereo.ini").string() + " -i " + d / "car.rawlog" +
                           " -o " + d / "out");
  ASSERT_EQ(r.rc, 0) << r.output;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out/summary.json"));
  EXPECT_EQ(s["vocabulary"], (moved / "share/orbis/vocab/orbis_k10l4.voc").lexically_normal().string());
  EXPECT_EQ(s["tracked_frames"], 21);
  // The source tree's path is nowhere in the program (a sanitizer build keeps source file names
  // for its reports: not checked there).
  if (io::AllocationBudget::enforced()) {
    const auto strings = test::run("grep -c -F " + test::quote(ORBIS_SOURCE_DIR) + " " + (moved / "bin/orbis").string());
    EXPECT_EQ(strings.output.substr(0, 1), "0") << "the installed program holds the source path " << ORBIS_SOURCE_DIR;
  }
  // A Debian package with its dependencies found by dpkg-shlibdeps.
  if (test::haveTool("cpack") && test::haveTool("dpkg-deb") && test::haveTool("dpkg-shlibdeps")) {
    const auto pack = test::run("cd " + test::quote(ORBIS_BINARY_DIR) + " && cpack -G DEB -B " + d / "deb");
    ASSERT_EQ(pack.rc, 0) << pack.output;
    const auto info = test::run("dpkg-deb -I " + d / "deb/orbis_*_amd64.deb" + " && dpkg-deb -c " + d / "deb/orbis_*_amd64.deb");
    EXPECT_EQ(info.rc, 0) << info.output;
    EXPECT_NE(info.output.find("Depends: "), std::string::npos) << info.output;
    EXPECT_NE(info.output.find("libmrpt-obs2.5"), std::string::npos) << info.output;
    EXPECT_NE(info.output.find("./usr/share/orbis/vocab/orbis_k10l4.voc"), std::string::npos) << info.output;
  } else {
    std::fprintf(stderr, "\n*** SKIPPING the .deb part: cpack, dpkg-deb or dpkg-shlibdeps missing ***\n\n");
  }
  // A wrong ORBIS_DATA_DIR is an error that says what it should be.
  const auto bad = test::run("ORBIS_DATA_DIR=" + d / "nowhere " + (moved / "bin/orbis").string() + " run -c " +
                             (moved / "share/orbis/config/sim_car_stereo.ini").string() + " -i " + d / "car.rawlog" + " -o " + d / "bad");
  EXPECT_EQ(bad.rc, 1) << bad.output;
  EXPECT_NE(bad.output.find("ORBIS_DATA_DIR="), std::string::npos) << bad.output;
  EXPECT_NE(bad.output.find("share/orbis"), std::string::npos) << bad.output;
}
