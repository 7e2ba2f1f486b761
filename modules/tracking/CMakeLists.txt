orbis_add_module(NAME tracking
  SOURCES src/Optimizer.cpp src/Matcher.cpp src/Pnp.cpp src/Tracker.cpp src/Relocaliser.cpp src/Initialiser.cpp src/LocalMapper.cpp src/TwoView.cpp
  DEPENDS orbis::map orbis::features orbis::core Eigen3::Eigen Ceres::ceres orbis::opencv
  TESTS tests/factors_test.cpp tests/far_points_test.cpp tests/pnp_test.cpp tests/tracker_test.cpp tests/local_mapper_test.cpp tests/two_view_test.cpp tests/mono_tracker_test.cpp tests/disparity_offset_test.cpp
  TEST_DEPENDS orbis::sim)
