orbis_add_module(NAME pipeline
  SOURCES src/StereoRun.cpp
  DEPENDS orbis::tracking orbis::io nlohmann_json::nlohmann_json
  PRIVATE_DEPENDS orbis::opencv)
