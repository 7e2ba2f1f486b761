orbis_add_module(NAME multiagent
  SOURCES src/MultiAgentParams.cpp src/InterMapMatcher.cpp src/HolisticIndex.cpp src/LidarLinks.cpp src/MergedMap.cpp src/Server.cpp
  DEPENDS orbis::pipeline orbis::mapping orbis::appearance orbis::backend orbis::map orbis::features orbis::core nlohmann_json::nlohmann_json
  PRIVATE_DEPENDS orbis::opencv
  TESTS tests/multiagent_test.cpp
  TEST_DEPENDS orbis::sim)
