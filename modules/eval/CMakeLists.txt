orbis_add_module(NAME eval
  SOURCES src/Metrics.cpp src/Report.cpp
  DEPENDS orbis::io orbis::plot nlohmann_json::nlohmann_json
  TESTS tests/metrics_test.cpp)
