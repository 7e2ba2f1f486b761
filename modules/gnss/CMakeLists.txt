orbis_add_module(NAME gnss
  SOURCES src/Gnss.cpp src/Alignment.cpp src/GpsSlam.cpp
  DEPENDS orbis::io orbis::inertial orbis::core Eigen3::Eigen
  TESTS tests/gnss_test.cpp)
