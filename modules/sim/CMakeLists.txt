orbis_add_module(NAME sim
  SOURCES src/Texture.cpp src/World.cpp src/Renderer.cpp
  DEPENDS orbis::core orbis::io orbis::opencv Eigen3::Eigen
  TESTS tests/renderer_test.cpp)
