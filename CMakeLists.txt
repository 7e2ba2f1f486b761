cmake_minimum_required(VERSION 3.22)
project(orbis VERSION 0.1.0 LANGUAGES CXX)

option(ORBIS_BUILD_TESTS "Build unit and integration tests" ON)
option(ORBIS_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

set(ORBIS_SANITIZE "" CACHE STRING "Build every Orbis target with these sanitizers (address,undefined or thread; scripts/sanitize.sh)")
if(ORBIS_SANITIZE)
  add_compile_options(-fsanitize=${ORBIS_SANITIZE} -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=${ORBIS_SANITIZE})
  if(ORBIS_SANITIZE MATCHES "thread")
    # GCC's target_clones resolvers run while the dynamic loader relocates, before TSan's
    # runtime is up, and crash there when instrumented: one plain version of each.
    add_compile_definitions(ORBIS_NO_TARGET_CLONES)
  endif()
endif()

if(ORBIS_BUILD_FUZZERS)
  # Instrument every Orbis library for coverage and sanitizers (MRPT itself is not instrumented).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(OrbisDependencies)
include(OrbisHelpers)

if(ORBIS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

# Where tests find ../shared/datasets (absent on machines without it: tests skip loudly).
set(ORBIS_DATASETS_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared/datasets" CACHE PATH
    "Folder of real dataset extracts used by tests and benchmarks")

add_subdirectory(modules)
add_subdirectory(apps)
include(OrbisInstall)
if(ORBIS_BUILD_TESTS)
  add_subdirectory(tests)
endif()

if(ORBIS_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
