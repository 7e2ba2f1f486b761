# libFuzzer targets (configure with CC=clang CXX=clang++ -DORBIS_BUILD_FUZZERS=ON).
# Run: ./build-fuzz/fuzz/fuzz_ini -max_total_time=180 fuzz/corpus/ini
foreach(name ini rawlog import vocabulary mapfile appmap)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined -g)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
target_link_libraries(fuzz_ini PRIVATE orbis::core orbis::io orbis::eval orbis::inspect)
target_link_libraries(fuzz_rawlog PRIVATE orbis::io)
target_link_libraries(fuzz_import PRIVATE orbis::io)
target_link_libraries(fuzz_vocabulary PRIVATE orbis::features)
target_link_libraries(fuzz_mapfile PRIVATE orbis::pipeline)
target_link_libraries(fuzz_appmap PRIVATE orbis::appearance)
