# Integration tests: the orbis program and MRPT's rawlog-edit on real dataset extracts
# (../shared/datasets; skipped loudly when absent) and on the bundled sample log.
add_executable(orbis_integration_tests integration_test.cpp datasets_test.cpp capture_test.cpp install_test.cpp soak_test.cpp appearance_test.cpp sweep_test.cpp multiagent_test.cpp)
target_link_libraries(orbis_integration_tests PRIVATE orbis::io orbis::inspect orbis::eval
                      GTest::gtest GTest::gtest_main)
target_compile_options(orbis_integration_tests PRIVATE -Wall -Wextra)
target_compile_definitions(orbis_integration_tests PRIVATE
  ORBIS_DATASETS_DIR="${ORBIS_DATASETS_DIR}"
  ORBIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  ORBIS_BIN="$<TARGET_FILE:orbis>"
  ORBIS_BINARY_DIR="${PROJECT_BINARY_DIR}")
add_dependencies(orbis_integration_tests orbis)
gtest_discover_tests(orbis_integration_tests DISCOVERY_TIMEOUT 60
  PROPERTIES LABELS "integration" TIMEOUT 600)
