orbis_add_module(NAME mapping
  SOURCES src/Cloud.cpp src/Grid.cpp src/Icp.cpp src/MapBuilder.cpp
  DEPENDS orbis::map orbis::core orbis::opencv Eigen3::Eigen mrpt::maps orbis::octomap nlohmann_json::nlohmann_json
  TESTS tests/cloud_test.cpp tests/grid_test.cpp tests/icp_test.cpp tests/map_builder_test.cpp)
