# orbis_add_module(NAME <name> SOURCES ... DEPENDS ... [PRIVATE_DEPENDS ...] [TESTS ...] [TEST_DEPENDS ...])
# Creates library orbis_<name> (alias orbis::<name>) from modules/<name>/{include,src,tests}.
function(orbis_add_module)
  cmake_parse_arguments(M "" "NAME" "SOURCES;DEPENDS;PRIVATE_DEPENDS;TESTS;TEST_DEPENDS" ${ARGN})
  set(target orbis_${M_NAME})
  add_library(${target} STATIC ${M_SOURCES})
  add_library(orbis::${M_NAME} ALIAS ${target})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
  target_link_libraries(${target} PUBLIC ${M_DEPENDS} PRIVATE ${M_PRIVATE_DEPENDS})
  target_compile_options(${target} PRIVATE -Wall -Wextra)
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  if(ORBIS_BUILD_TESTS AND M_TESTS)
    set(test_target ${target}_tests)
    add_executable(${test_target} ${M_TESTS})
    target_link_libraries(${test_target} PRIVATE ${target} ${M_TEST_DEPENDS} GTest::gtest GTest::gtest_main)
    target_include_directories(${test_target} PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
    target_compile_options(${test_target} PRIVATE -Wall -Wextra)
    target_compile_definitions(${test_target} PRIVATE
      ORBIS_DATASETS_DIR="${ORBIS_DATASETS_DIR}"
      ORBIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    gtest_discover_tests(${test_target} DISCOVERY_TIMEOUT 60
      PROPERTIES LABELS "unit;${M_NAME}")
  endif()
endfunction()
