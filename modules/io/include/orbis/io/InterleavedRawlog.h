/** \file InterleavedRawlog.h
 * Several rawlogs read as one stream in time order: how a multi-agent server sees its clients'
 * logs (each vehicle records its own; the server receives their data as it happens). Each item
 * says which log it came from.
 *
 * MRPT resolves relative external image names against one process-wide folder
 * (`CImage::setImagesPathBase`), which cannot serve two logs at once: each item's external images
 * are made absolute against its own log's image folder before it is handed out, so they load
 * whatever the process-wide folder says.
 */
#pragma once

#include <exception>
#include <memory>
#include <string>
#include <vector>

#include "orbis/io/Rawlog.h"

namespace orbis::io {

class InterleavedRawlogReader {
 public:
  /** Opens every log (InputError naming the first that cannot be opened). `images_dirs`: one per
   * log, or empty for each log's default (as RawlogReader). */
  explicit InterleavedRawlogReader(const std::vector<std::string>& paths, const std::vector<std::string>& images_dirs = {});
  ~InterleavedRawlogReader();
  InterleavedRawlogReader(const InterleavedRawlogReader&) = delete;
  InterleavedRawlogReader& operator=(const InterleavedRawlogReader&) = delete;

  /** The next item of the log whose next observation is the earliest (ties: the lower log
   * index; an action, which has no time stamp, goes with its log's last observation time);
   * false once every log is exhausted. `log` is the index of its log in `paths`. A corrupt or
   * truncated log throws its RawlogError (naming the file) when its bad object is reached in
   * time order; every item before it has been handed out. */
  bool next(size_t& log, RawlogItem& item);

  size_t logs() const { return sources_.size(); }
  const RawlogReader& reader(size_t log) const { return *sources_.at(log).reader; }

 private:
  struct Source {
    std::unique_ptr<RawlogReader> reader;
    RawlogItem head;
    bool has_head = false;
    std::exception_ptr error;  ///< the log's read error, handed out at its place in time order
    double head_time = 0, last_time = -1e300;
  };
  void advance(Source& s);
  std::vector<Source> sources_;
};

}  // namespace orbis::io
