orbis_add_module(NAME map
  SOURCES src/Frame.cpp src/Map.cpp src/MapSerial.cpp src/KeyFrameDatabase.cpp src/Atlas.cpp src/Constraints.cpp
  DEPENDS orbis::features orbis::gnss orbis::inertial orbis::core Eigen3::Eigen orbis::opencv
  TESTS tests/atlas_test.cpp tests/correction_test.cpp tests/map_serial_test.cpp)
