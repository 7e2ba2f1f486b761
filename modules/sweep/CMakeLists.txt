orbis_add_module(NAME sweep
  SOURCES src/Sweep.cpp src/Report.cpp
  DEPENDS orbis::eval orbis::sim orbis::io orbis::core nlohmann_json::nlohmann_json
  PRIVATE_DEPENDS orbis::opencv
  TESTS tests/sweep_test.cpp)
