#include "orbis/io/InterleavedRawlog.h"

#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationStereoImages.h>
#include <mrpt/system/datetime.h>

#include <filesystem>
#include <utility>

#include "orbis/io/Time.h"

namespace fs = std::filesystem;

namespace orbis::io {
InterleavedRawlogReader::InterleavedRawlogReader(const std::vector<std::string>& paths, const std::vector<std::string>& images_dirs) {
  if (!images_dirs.empty() && images_dirs.size() != paths.size())
    throw core::InputError("interleaved logs: " + std::to_string(paths.size()) + " logs but " + std::to_string(images_dirs.size()) +
                           " image folders");
  sources_.resize(paths.size());
  for (size_t i = 0; i < paths.size(); ++i) {
    sources_[i].reader = std::make_unique<RawlogReader>(paths[i], images_dirs.empty() ? "" : images_dirs[i]);
    advance(sources_[i]);
  }
}

InterleavedRawlogReader::~InterleavedRawlogReader() = default;

void InterleavedRawlogReader::advance(Source& s) {
  try {
    s.has_head = s.reader->next(s.head);
  } catch (const RawlogError&) {
    // Kept, and thrown when this log's turn comes (just after its last good item).
    s.error = std::current_exception();
    s.has_head = true;
    s.head_time = s.last_time;
    return;
  }
  if (!s.has_head) return;
  const bool stamped = s.head.observation && s.head.observation->timestamp != INVALID_TIMESTAMP;
  s.head_time = stamped ? toUnixSeconds(s.head.observation->timestamp) : s.last_time;
}

bool InterleavedRawlogReader::next(size_t& log, RawlogItem& item) {
  Source* best = nullptr;
  for (auto& s : sources_)
    if (s.has_head && (!best || s.head_time < best->head_time)) best = &s;
  if (!best) return false;
  log = static_cast<size_t>(best - sources_.data());
  if (best->error) {
    best->has_head = false;
    std::rethrow_exception(std::exchange(best->error, nullptr));
  }
  item = std::move(best->head);
  absolutiseImages(item, best->reader->imagesDir());
  if (item.observation && item.observation->timestamp != INVALID_TIMESTAMP) best->last_time = best->head_time;
  advance(*best);
  return true;
}

}  // namespace orbis::io
