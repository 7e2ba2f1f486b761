orbis_add_module(NAME appearance
  SOURCES src/L1.cpp src/Descriptor.cpp src/AppearanceMap.cpp src/PlaceRecognition.cpp src/GeoAlignment.cpp src/AppearanceParams.cpp
  DEPENDS orbis::io orbis::core orbis::opencv Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPENDS orbis::opencv_dnn
  TESTS tests/l1_test.cpp tests/appearance_map_test.cpp tests/geo_alignment_test.cpp tests/onnx_descriptor_test.cpp
  TEST_DEPENDS orbis::sim)
