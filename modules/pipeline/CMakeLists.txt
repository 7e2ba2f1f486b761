orbis_add_module(NAME pipeline
  SOURCES src/StereoRun.cpp src/GnssAssist.cpp
  DEPENDS orbis::tracking orbis::gnss orbis::io nlohmann_json::nlohmann_json
  PRIVATE_DEPENDS orbis::opencv)
