orbis_add_module(NAME features
  SOURCES src/OrbExtractor.cpp src/StereoMatcher.cpp src/Vocabulary.cpp
  DEPENDS orbis::core orbis::opencv
  TESTS tests/orb_test.cpp tests/vocabulary_test.cpp
  TEST_DEPENDS orbis::sim)
