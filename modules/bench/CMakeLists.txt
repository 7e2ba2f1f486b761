orbis_add_module(NAME bench
  SOURCES src/Cases.cpp
  DEPENDS orbis::pipeline orbis::eval orbis::sim orbis::io orbis::features
  PRIVATE_DEPENDS orbis::opencv
  TESTS tests/bench_test.cpp)
target_compile_definitions(orbis_bench PRIVATE ORBIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
