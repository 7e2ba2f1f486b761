orbis_add_module(NAME bench
  SOURCES src/Cases.cpp src/AppearanceCases.cpp src/MultiAgentCases.cpp
  DEPENDS orbis::multiagent orbis::appearance orbis::pipeline orbis::eval orbis::sim orbis::io orbis::features
  PRIVATE_DEPENDS orbis::opencv
  TESTS tests/bench_test.cpp)
