orbis_add_module(NAME core
  SOURCES src/Strings.cpp src/Binary.cpp src/Ini.cpp src/Params.cpp src/Log.cpp src/Sim3.cpp src/Paths.cpp src/Process.cpp
  DEPENDS mrpt::config Eigen3::Eigen
  TESTS tests/strings_test.cpp tests/ini_test.cpp tests/params_test.cpp tests/sim3_test.cpp)
