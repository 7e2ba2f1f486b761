/** Internal helpers shared by the importers. */
#pragma once

#include <mrpt/obs/CObservation.h>

#include <string>
#include <vector>

#include "orbis/io/Importers.h"
#include "orbis/io/Rawlog.h"

namespace orbis::io::detail {

/** Observations gathered from several streams, written in time order (stable for ties). */
class TimeOrderedWriter {
 public:
  void add(const mrpt::obs::CObservation::Ptr& obs, int stream_priority);
  /** Sorts and writes; fills counts and time span of `result`. */
  void writeTo(RawlogWriter& writer, ImportResult& result);

 private:
  struct Entry {
    double time_s;
    int priority;
    size_t order;
    mrpt::obs::CObservation::Ptr obs;
  };
  std::vector<Entry> entries_;
};

/** Copies `source` into the writer's image folder as `name`; returns the name to store. */
std::string copyImage(RawlogWriter& writer, const std::string& source, const std::string& name);

/** Reads a text file's non-empty lines with their numbers. */
std::vector<std::pair<int, std::string>> readLines(const std::string& path);

/** Camera-on-vehicle pose for a forward-looking camera (z forward, x right, y down). */
mrpt::poses::CPose3D forwardCameraPose();

void requireFolder(const std::string& path, const std::string& what);
void requireFile(const std::string& path, const std::string& what);

}  // namespace orbis::io::detail
