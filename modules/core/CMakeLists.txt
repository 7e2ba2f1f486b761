orbis_add_module(NAME core
  SOURCES src/Strings.cpp src/Ini.cpp src/Params.cpp src/Log.cpp
  DEPENDS mrpt::config
  TESTS tests/strings_test.cpp tests/ini_test.cpp tests/params_test.cpp)
