orbis_add_module(NAME io
  SOURCES src/Time.cpp src/Rawlog.cpp src/Gps.cpp src/Sensors.cpp src/Trajectory.cpp
          src/GeoWriters.cpp src/LocalFrame.cpp src/ImportCommon.cpp src/ImportEuroc.cpp
          src/ImportKitti.cpp src/ImportOxts.cpp src/ImportImages.cpp src/ImportCsv.cpp
          src/Exif.cpp src/Calibration.cpp src/AllocationBudget.cpp src/InterleavedRawlog.cpp
          src/GpsCompat.cpp src/JpegGuard.cpp
  DEPENDS orbis::core mrpt::obs mrpt::maps mrpt::io mrpt::img mrpt::poses mrpt::serialization
          orbis::opencv Eigen3::Eigen
  PRIVATE_DEPENDS orbis::geographiclib orbis::exif nlohmann_json::nlohmann_json
  TESTS tests/time_test.cpp tests/rawlog_test.cpp tests/gps_test.cpp tests/trajectory_test.cpp
        tests/sensors_test.cpp tests/importers_test.cpp tests/gps_compat_test.cpp)
