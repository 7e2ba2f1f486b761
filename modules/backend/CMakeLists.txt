orbis_add_module(NAME backend
  SOURCES src/PoseGraph.cpp src/LoopClosing.cpp src/Backend.cpp src/G2o.cpp
  DEPENDS orbis::tracking orbis::map orbis::features orbis::core Eigen3::Eigen Ceres::ceres
  TESTS tests/factors_test.cpp tests/pose_graph_test.cpp tests/loop_closing_test.cpp
  TEST_DEPENDS orbis::sim)
