add_executable(orbis main.cpp AppConfig.cpp Interrupt.cpp VerbCommon.cpp VerbConfig.cpp VerbImport.cpp
               VerbInspect.cpp VerbEval.cpp VerbSimulate.cpp VerbBench.cpp VerbRun.cpp VerbVocab.cpp VerbCompare.cpp VerbAppearance.cpp VerbSweep.cpp)
target_link_libraries(orbis PRIVATE orbis::io orbis::sim orbis::eval orbis::inspect orbis::pipeline orbis::multiagent orbis::appearance orbis::bench orbis::sweep CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(orbis PRIVATE -Wall -Wextra)
set_target_properties(orbis PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
