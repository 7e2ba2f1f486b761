orbis_add_module(NAME sim
  SOURCES src/Texture.cpp src/World.cpp src/Renderer.cpp src/Route.cpp src/SimParams.cpp
          src/SensorModels.cpp src/Simulator.cpp src/Lidar.cpp
  DEPENDS orbis::core orbis::io orbis::opencv Eigen3::Eigen
  TESTS tests/renderer_test.cpp tests/sim_test.cpp)
