/** \file Rawlog.h
 * Streaming access to MRPT rawlogs in both formats (observations-only, and action/sensory-frame),
 * gzip-compressed or plain, with external image folders (`<name>_Images/`). The reader holds one
 * serialized object at a time; it never loads a whole log.
 */
#pragma once

#include <mrpt/obs/CAction.h>
#include <mrpt/obs/CObservation.h>
#include <mrpt/serialization/CSerializable.h>

#include <cstdint>
#include <deque>
#include <memory>
#include <string>

#include "orbis/core/Error.h"

namespace mrpt::io {
class CFileGZInputStream;
class CFileGZOutputStream;
}  // namespace mrpt::io
namespace mrpt::serialization {
class CArchive;
}

namespace orbis::io {

enum class RawlogFormat { Unknown, ObservationsOnly, ActionSensoryFrame, Mixed };
std::string toString(RawlogFormat f);

/** One observation or action, with where it came from in the file. */
struct RawlogItem {
  size_t object_index = 0;     ///< index of the top-level serialized object (0-based)
  uint64_t byte_offset = 0;    ///< uncompressed byte offset where that object starts
  size_t frame_index = 0;      ///< sensory-frame / action-collection number, or object index
  mrpt::obs::CObservation::Ptr observation;  ///< set for observations
  mrpt::obs::CAction::Ptr action;            ///< set for actions (odometry increments)
};

/** A corrupt or truncated log: names the file, object index and byte offset. */
class RawlogError : public core::InputError {
 public:
  RawlogError(const std::string& message, size_t object_index, uint64_t byte_offset)
      : core::InputError(message), object_index_(object_index), byte_offset_(byte_offset) {}
  size_t objectIndex() const { return object_index_; }
  uint64_t byteOffset() const { return byte_offset_; }

 private:
  size_t object_index_;
  uint64_t byte_offset_;
};

/** Streams a rawlog. next() throws RawlogError at a corrupt object; items before it stay valid,
 * and later calls return false. */
class RawlogReader {
 public:
  /** Opens `path`; throws InputError if missing or unreadable. Sets MRPT's external image base
   * folder to `<stem>_Images` beside the log when it exists (else the log's folder), unless
   * `images_dir` is given. */
  explicit RawlogReader(const std::string& path, const std::string& images_dir = "");
  ~RawlogReader();
  RawlogReader(const RawlogReader&) = delete;
  RawlogReader& operator=(const RawlogReader&) = delete;

  bool next(RawlogItem& item);

  RawlogFormat format() const { return format_; }
  const std::string& path() const { return path_; }
  const std::string& imagesDir() const { return images_dir_; }
  size_t objectsRead() const { return objects_read_; }
  /** True when the file is gzip-compressed. */
  bool compressed() const { return compressed_; }

 private:
  bool readObject();
  std::string path_;
  std::string images_dir_;
  std::unique_ptr<mrpt::io::CFileGZInputStream> file_;
  std::unique_ptr<mrpt::serialization::CArchive> archive_;
  std::deque<RawlogItem> pending_;
  RawlogFormat format_ = RawlogFormat::Unknown;
  size_t objects_read_ = 0;
  size_t frames_ = 0;
  bool finished_ = false;
  bool compressed_ = false;
  uint64_t file_bytes_ = 0;  ///< the file's size on disk (bounds what an object may allocate)
};

/** Makes the external image files of `item`'s camera observations absolute against `dir` (a
 * reader's imagesDir()). MRPT resolves relative names against one process-wide folder
 * (CImage::setImagesPathBase), which cannot serve two logs read at once (a multi-agent run):
 * an absolute name loads from its own log's folder whatever that folder is. */
void absolutiseImages(const RawlogItem& item, const std::string& dir);

/** Writes an observations-only rawlog (gzip, as rawlog-grabber does), with an external image
 * folder `<stem>_Images/` created on demand. */
class RawlogWriter {
 public:
  explicit RawlogWriter(const std::string& path, int compression_level = 1);
  ~RawlogWriter();
  RawlogWriter(const RawlogWriter&) = delete;
  RawlogWriter& operator=(const RawlogWriter&) = delete;

  void write(const mrpt::serialization::CSerializable& object);
  /** Absolute path of the external image folder (created on first call). */
  std::string imagesDir();
  /** Name of the images folder relative to the log's folder (what CImage stores). */
  std::string imagesDirName() const;
  size_t count() const { return count_; }
  void close();

 private:
  std::string path_;
  std::unique_ptr<mrpt::io::CFileGZOutputStream> file_;
  std::unique_ptr<mrpt::serialization::CArchive> archive_;
  size_t count_ = 0;
};

/** What embedImages did. */
struct EmbedResult {
  size_t objects = 0;           ///< observations copied
  size_t images = 0;            ///< external images now inside the log
  size_t actions_left_out = 0;  ///< actions of a sensory-frame log (odometry increments): not copied
};

/** Copies the observations of rawlog `in` to the observations-only rawlog `out` with every external image (of CObservationImage and
 * CObservationStereoImages) loaded into the log itself: a self-contained file that rawlog-edit
 * and RawlogViewer read from any folder. Throws InputError naming the first image file missing
 * or unreadable; `out` is then removed. `in` and `out` must differ. */
EmbedResult embedImages(const std::string& in, const std::string& out);

/** Registers every MRPT observation class (idempotent; the reader calls it). */
void registerMrptClasses();

/** `<dir>/<stem>_Images` for a rawlog path. */
std::string defaultImagesDir(const std::string& rawlog_path);

}  // namespace orbis::io
