orbis_add_module(NAME inertial
  SOURCES src/Imu.cpp
  DEPENDS orbis::core Eigen3::Eigen
  TESTS tests/imu_test.cpp)
