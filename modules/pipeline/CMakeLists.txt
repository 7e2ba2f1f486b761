orbis_add_module(NAME pipeline
  SOURCES src/Run.cpp src/FrameSource.cpp src/SensorSync.cpp src/SlamSystem.cpp src/MapFile.cpp src/Localization.cpp src/Outputs.cpp src/GnssAssist.cpp src/ImuAssist.cpp src/AppearanceAssist.cpp
  DEPENDS orbis::appearance orbis::backend orbis::mapping orbis::tracking orbis::map orbis::gnss orbis::inertial orbis::io nlohmann_json::nlohmann_json
  PRIVATE_DEPENDS orbis::opencv
  TESTS tests/sync_test.cpp tests/gnss_assist_test.cpp tests/events_test.cpp tests/map_file_test.cpp tests/lidar_scans_test.cpp
  TEST_DEPENDS orbis::sim)
