#include "AppConfig.h"

#include <filesystem>
#include <fstream>

#include "orbis/core/Error.h"
#include "orbis/core/Paths.h"
#include "orbis/eval/Metrics.h"
#include "orbis/inspect/Inspector.h"
#include "orbis/io/Importers.h"
#include "orbis/io/Sensors.h"
#include "orbis/sim/SimParams.h"
#include "orbis/gnss/Gnss.h"
#include "orbis/pipeline/Run.h"
#include "orbis/multiagent/MultiAgentParams.h"
#include "orbis/features/Vocabulary.h"

namespace orbis::app {

std::string shippedVocabulary() { return core::dataDir() + "/vocab/orbis_k10l4.voc"; }

core::ConfigSchema makeSchema() {
  core::ConfigSchema s;
  s.add<io::SensorParams>();
  s.add<io::ImportParams>();
  s.add<inspect::InspectParams>();
  s.add<pipeline::RunParams>();
  s.add<features::OrbParams>();
  s.add<features::StereoParams>();
  s.add<tracking::TrackingParams>();
  s.add<tracking::LocalMappingParams>();
  s.add<backend::BackendParams>();
  s.add<backend::LoopClosingParams>();
  s.add<inertial::ImuParams>();
  s.add<mapping::MappingParams>();
  s.add<mapping::CloudParams>();
  s.add<mapping::GridParams>();
  s.add<mapping::OctomapParams>();
  s.add<gnss::GnssParams>();
  s.add<pipeline::SyncParams>();
  s.add<pipeline::LocalizationParams>();
  s.add<appearance::AppearanceParams>();
  s.add<multiagent::MultiAgentParams>();
  s.add<features::VocabularyParams>();
  s.add<eval::EvalParams>();
  s.add<sim::SimParams>();
  s.add<sim::SimWorldParams>();
  s.add<sim::SimRouteParams>();
  s.add<sim::SimCameraParams>();
  s.add<sim::SimPhotometryParams>();
  s.add<sim::SimImuParams>();
  s.add<sim::SimGpsParams>();
  s.add<sim::SimLidarParams>();
  s.add<sim::SimStreetImagesParams>();
  s.add<sim::SimOdometryParams>();
  return s;
}

AppConfig::AppConfig(const std::string& path, const std::vector<std::string>& overrides)
    : schema_(makeSchema()), source_(path) {
  if (!path.empty()) doc_ = core::IniDocument::loadFile(path);
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    const auto dot = o.find('.');
    if (eq == std::string::npos || dot == std::string::npos || dot > eq)
      throw core::ConfigError("--set '" + o + "': expected section.key=value");
    doc_.set(o.substr(0, dot), o.substr(dot + 1, eq - dot - 1), o.substr(eq + 1));
  }
  schema_.checkDocument(doc_);
}

std::string AppConfig::effectiveIni() const {
  std::string out = "; Effective Orbis configuration";
  out += source_.empty() ? " (defaults)" : " (from " + source_ + ")";
  out += "\n\n";
  for (const auto& name : schema_.sectionNames()) {
    auto p = schema_.find(name)->cloneDefaults();
    p->load(doc_);
    out += p->toIni() + "\n";
  }
  return out;
}

void AppConfig::writeEffective(const std::string& path) const {
  const std::filesystem::path p(path);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
  std::ofstream out(path);
  if (!out) throw core::Error(path + ": cannot write");
  out << effectiveIni();
}

}  // namespace orbis::app
