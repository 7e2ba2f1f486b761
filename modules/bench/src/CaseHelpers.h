/** \file CaseHelpers.h
 * What the bench's case files share (Cases.cpp defines them).
 */
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "orbis/bench/Bench.h"
#include "orbis/pipeline/Run.h"
#include "orbis/sim/SimParams.h"

namespace orbis::bench {

/** A simulator configuration: rawlogs/<sim_ini> with `extra` (INI text) merged over it. */
sim::SimConfig simConfig(const Options& o, const std::string& sim_ini, const std::string& extra = "");
/** A run configuration: config/<share_ini>, `extra` and the bench's --set overrides. */
pipeline::RunConfig runConfig(const Options& o, const std::string& share_ini, const std::string& extra = "");

// Appearance maps (AppearanceCases.cpp).
std::vector<Metric> appearanceCityCase(const Options& o, const std::filesystem::path& w, bool repeated);
std::vector<Metric> appearanceL1Case(const Options& o, const std::filesystem::path& w);
std::vector<Metric> appearancePhotosCase(const Options& o, const std::filesystem::path& w);

// Multi-agent runs (MultiAgentCases.cpp).
std::vector<Metric> multiAgentPairCase(const Options& o, const std::filesystem::path& w);
std::vector<Metric> multiAgentThreeCase(const Options& o, const std::filesystem::path& w);
std::vector<Metric> multiAgentWorldsCase(const Options& o, const std::filesystem::path& w);

}  // namespace orbis::bench
