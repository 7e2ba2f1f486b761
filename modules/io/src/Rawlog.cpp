#include "orbis/io/Rawlog.h"

#include "orbis/io/AllocationBudget.h"

#include "GpsCompat.h"
#include "JpegGuard.h"

#include <csetjmp>
#include <csignal>

#include <algorithm>
#include <cstdint>
#include <mutex>

#include <mrpt/img/CImage.h>
#include <mrpt/io/CFileGZInputStream.h>
#include <mrpt/io/CFileGZOutputStream.h>
#include <mrpt/maps/registerAllClasses.h>
#include <mrpt/obs/registerAllClasses.h>
#include <mrpt/obs/CActionCollection.h>
#include <mrpt/obs/CObservationImage.h>
#include <mrpt/obs/CObservationStereoImages.h>
#include <mrpt/obs/CSensoryFrame.h>
#include <mrpt/serialization/CArchive.h>

#include <filesystem>
#include <fstream>

#include "orbis/core/Strings.h"

namespace fs = std::filesystem;

namespace orbis::io {

namespace {

// MRPT's deserialisers trust what they read further than lengths: fuzz_rawlog found a corrupt
// CActionRobotMovement2D that makes MRPT 2.5 read through a null pointer inside its
// serializeFrom (SIGSEGV). Such a crash inside MRPT's ReadObject, and only there, is turned into
// a corrupt-object error: a SIGSEGV / SIGBUS handler jumps back to the read when this thread is
// inside it, and otherwise hands the signal to the previous disposition (a crash elsewhere stays
// a crash). The read is abandoned after the jump (what MRPT had allocated for the object is
// leaked, once per file), and no later object of the file is read.
thread_local sigjmp_buf* t_fault_target = nullptr;
struct sigaction g_previous_segv, g_previous_bus;

void onFault(int sig, siginfo_t*, void*) {
  if (sigjmp_buf* target = t_fault_target) {
    t_fault_target = nullptr;
    siglongjmp(*target, sig);
  }
  // Not inside a read: restore what was there and return, so the faulting instruction runs again
  // and faults into the previous handler (or the default action: a core dump).
  ::sigaction(sig, sig == SIGSEGV ? &g_previous_segv : &g_previous_bus, nullptr);
}

void installFaultHandler() {
  static std::once_flag once;
  std::call_once(once, [] {
    struct sigaction sa {};
    sa.sa_sigaction = onFault;
    sa.sa_flags = SA_SIGINFO;
    sigemptyset(&sa.sa_mask);
    ::sigaction(SIGSEGV, &sa, &g_previous_segv);
    ::sigaction(SIGBUS, &sa, &g_previous_bus);
  });
}

/** Arms the jump target for the read in hand and disarms it on every way out. */
struct FaultTarget {
  sigjmp_buf buf;
  void arm() { t_fault_target = &buf; }
  ~FaultTarget() { t_fault_target = nullptr; }
};

}  // namespace

std::string toString(RawlogFormat f) {
  switch (f) {
    case RawlogFormat::Unknown:
      return "unknown";
    case RawlogFormat::ObservationsOnly:
      return "observations-only";
    case RawlogFormat::ActionSensoryFrame:
      return "action/sensory-frame";
    case RawlogFormat::Mixed:
      return "mixed";
  }
  return "unknown";
}

std::string defaultImagesDir(const std::string& rawlog_path) {
  const fs::path p(rawlog_path);
  std::string stem = p.filename().string();
  for (const char* ext : {".gz", ".rawlog"})
    if (stem.size() > std::strlen(ext) && stem.substr(stem.size() - std::strlen(ext)) == ext)
      stem = stem.substr(0, stem.size() - std::strlen(ext));
  return (p.parent_path() / (stem + "_Images")).string();
}

void registerMrptClasses() {
  // Explicit calls keep mrpt-obs and mrpt-maps linked under --as-needed, so that every
  // observation class (CObservationPointCloud lives in mrpt-maps) can be deserialised.
  static const bool done = [] {
    mrpt::obs::registerAllClasses_mrpt_obs();
    mrpt::maps::registerAllClasses_mrpt_maps();
    return true;
  }();
  (void)done;
  // After MRPT's own registration (and again should anything have registered MRPT's factory
  // since): CObservationGPS objects are read by the memory-safe reader of GpsCompat.h.
  detail::installSafeGpsReader();
  // A corrupt embedded JPEG image throws instead of ending the process (JpegGuard.cpp).
  (void)detail::jpegGuardInstalled();
}

RawlogReader::RawlogReader(const std::string& path, const std::string& images_dir) : path_(path) {
  registerMrptClasses();
  if (!fs::exists(path)) throw core::InputError(path + ": rawlog not found");
  if (fs::is_directory(path)) throw core::InputError(path + ": is a folder, not a rawlog file");
  {
    std::ifstream probe(path, std::ios::binary);
    unsigned char magic[2] = {0, 0};
    probe.read(reinterpret_cast<char*>(magic), 2);
    compressed_ = probe.gcount() == 2 && magic[0] == 0x1f && magic[1] == 0x8b;
  }
  file_ = std::make_unique<mrpt::io::CFileGZInputStream>();
  if (!file_->open(path)) throw core::InputError(path + ": cannot open rawlog");
  {
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    file_bytes_ = ec ? 0 : static_cast<uint64_t>(size);
  }
  archive_ = std::make_unique<mrpt::serialization::CArchiveStreamBase<mrpt::io::CFileGZInputStream>>(
      *file_);
  if (!images_dir.empty()) {
    images_dir_ = images_dir;
  } else {
    const std::string d = defaultImagesDir(path);
    images_dir_ = fs::is_directory(d) ? d : fs::absolute(fs::path(path)).parent_path().string();
  }
  // MRPT resolves relative external image names against this process-wide folder (for code
  // that loads an item's images without absolutiseImages(); two readers on two threads: the
  // last one's). Absolute names do not read it.
  {
    static std::mutex base_mutex;
    std::lock_guard<std::mutex> lock(base_mutex);
    mrpt::img::CImage::setImagesPathBase(images_dir_);
  }
}

RawlogReader::~RawlogReader() = default;

void absolutiseImage(mrpt::img::CImage& img, const std::string& dir) {
  if (!img.isExternallyStored()) return;
  const fs::path p(img.getExternalStorageFile());
  if (p.is_absolute()) return;
  img.setExternalStorage(fs::absolute(fs::path(dir) / p).lexically_normal().string());  // absolute also for a relative log path
}

void absolutiseImages(const RawlogItem& item, const std::string& dir) {
  if (!item.observation) return;
  if (auto st = std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(item.observation)) {
    absolutiseImage(st->imageLeft, dir);
    if (st->hasImageRight) absolutiseImage(st->imageRight, dir);
    if (st->hasImageDisparity) absolutiseImage(st->imageDisparity, dir);
  } else if (auto im = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(item.observation)) {
    absolutiseImage(im->image, dir);
  }
}


bool RawlogReader::readObject() {
  const uint64_t offset = file_->getPosition();
  mrpt::serialization::CSerializable::Ptr object;
  try {
    // What the rest of the file can hold bounds what reading one object may allocate: a plain
    // file its bytes left, a gzip file deflate's largest ratio (1032:1) times its size. Lengths
    // and counts beyond that are corrupt, and fail before MRPT allocates for them.
    const uint64_t left = compressed_ ? file_bytes_ * 1100 : (file_bytes_ > offset ? file_bytes_ - offset : 0);
    const uint64_t single = std::min<uint64_t>(4 * left + (8u << 20), SIZE_MAX / 4);
    AllocationBudget budget(static_cast<size_t>(single), static_cast<size_t>(2 * single + (32u << 20)));
    installFaultHandler();
    FaultTarget fault;
    if (const int sig = sigsetjmp(fault.buf, 1); sig != 0) {
      finished_ = true;
      throw RawlogError(path_ + ": corrupt rawlog at object #" + std::to_string(objects_read_) + ", byte offset " +
                            std::to_string(offset) + ": MRPT's deserialiser crashed on it (" +
                            (sig == SIGSEGV ? "invalid memory access" : "bus error") + "); no later object is read",
                        objects_read_, offset);
    }
    fault.arm();
    object = archive_->ReadObject();
  } catch (const mrpt::serialization::CExceptionEOF&) {
    finished_ = true;
    if (file_->getPosition() == offset) return false;  // clean end of file
    throw RawlogError(path_ + ": truncated rawlog: object #" + std::to_string(objects_read_) +
                          " starting at byte offset " + std::to_string(offset) +
                          " ends prematurely (" + std::to_string(objects_read_) +
                          " complete objects were read)",
                      objects_read_, offset);
  } catch (const std::bad_alloc&) {
    finished_ = true;
    throw RawlogError(path_ + ": corrupt rawlog at object #" + std::to_string(objects_read_) + ", byte offset " + std::to_string(offset) +
                          ": a length or count in it asks for more memory than the rest of the file can hold",
                      objects_read_, offset);
  } catch (const RawlogError&) {
    throw;  // MRPT crashed on the object: already worded
  } catch (const std::exception& e) {
    finished_ = true;
    // MRPT's exception text spans several lines (banner, source locations, message): keep the
    // message lines only.
    std::string what;
    for (const auto& line : core::split(e.what(), "\n")) {
      const std::string t = core::trim(line);
      if (t.empty() || core::startsWith(t, "====") || t.find(".cpp:") != std::string::npos ||
          t.find(".h:") != std::string::npos)
        continue;
      what += (what.empty() ? "" : " ") + t;
    }
    // Nested MRPT exceptions: name the outer object's class and give the innermost message.
    std::string cls;
    const auto tpos = what.find("typed object '");
    if (tpos != std::string::npos) cls = what.substr(tpos + 14, what.find('\'', tpos + 14) - tpos - 14);
    const auto mpos = what.rfind("Message:");
    if (mpos != std::string::npos) what = core::trim(what.substr(mpos + 8));
    // A plain exception thrown inside a deserialiser (Orbis's GPS reader) has no "Message:" of
    // its own: MRPT appends its text after "Original exception:".
    const auto opos = what.rfind("Original exception:");
    if (opos != std::string::npos && !core::trim(what.substr(opos + 19)).empty()) what = core::trim(what.substr(opos + 19));
    for (const char* cut : {" from mrpt::io::", " Call stack backtrace"}) {
      const auto at = what.find(cut);
      if (at != std::string::npos) what = what.substr(0, at);
    }
    // MRPT blames its own deserialiser when an object's bytes do not end where its reader stops;
    // in a log that is corruption (or a writer of another layout), not a bug to report.
    if (what.find("end-flag missing") != std::string::npos)
      what = "the object's contents do not end where its end-of-object flag should be (corrupt bytes)";
    if (what.empty()) what = "unreadable object";
    if (what.size() > 200) what = what.substr(0, 200) + "...";
    if (!cls.empty()) what = "in " + cls + ": " + what;
    throw RawlogError(path_ + ": corrupt rawlog at object #" + std::to_string(objects_read_) +
                          ", byte offset " + std::to_string(offset) + ": " + what,
                      objects_read_, offset);
  }
  if (!object) {
    finished_ = true;
    throw RawlogError(path_ + ": null object #" + std::to_string(objects_read_) +
                          " at byte offset " + std::to_string(offset),
                      objects_read_, offset);
  }
  const size_t index = objects_read_++;
  auto mark = [&](RawlogFormat f) {
    if (format_ == RawlogFormat::Unknown)
      format_ = f;
    else if (format_ != f)
      format_ = RawlogFormat::Mixed;
  };
  if (auto obs = std::dynamic_pointer_cast<mrpt::obs::CObservation>(object)) {
    mark(RawlogFormat::ObservationsOnly);
    RawlogItem item;
    item.object_index = index;
    item.byte_offset = offset;
    item.frame_index = frames_++;
    item.observation = obs;
    pending_.push_back(std::move(item));
  } else if (auto sf = std::dynamic_pointer_cast<mrpt::obs::CSensoryFrame>(object)) {
    mark(RawlogFormat::ActionSensoryFrame);
    const size_t frame = frames_++;
    for (const auto& o : *sf) {
      if (!o) continue;
      RawlogItem item;
      item.object_index = index;
      item.byte_offset = offset;
      item.frame_index = frame;
      item.observation = o;
      pending_.push_back(std::move(item));
    }
  } else if (auto ac = std::dynamic_pointer_cast<mrpt::obs::CActionCollection>(object)) {
    mark(RawlogFormat::ActionSensoryFrame);
    for (size_t i = 0; i < ac->size(); ++i) {
      RawlogItem item;
      item.object_index = index;
      item.byte_offset = offset;
      item.frame_index = frames_;
      item.action = ac->get(i);
      pending_.push_back(std::move(item));
    }
  } else {
    // Other serializable objects (e.g. maps) are legal in a file but carry no sensor data.
    mark(RawlogFormat::Mixed);
  }
  return true;
}

bool RawlogReader::next(RawlogItem& item) {
  while (pending_.empty()) {
    if (finished_) return false;
    if (!readObject()) return false;
  }
  item = std::move(pending_.front());
  pending_.pop_front();
  return true;
}

RawlogWriter::RawlogWriter(const std::string& path, int compression_level) : path_(path) {
  const fs::path p(path);
  if (p.has_parent_path()) fs::create_directories(p.parent_path());
  file_ = std::make_unique<mrpt::io::CFileGZOutputStream>();
  if (!file_->open(path, compression_level))
    throw core::InputError(path + ": cannot create rawlog for writing");
  archive_ =
      std::make_unique<mrpt::serialization::CArchiveStreamBase<mrpt::io::CFileGZOutputStream>>(
          *file_);
}

RawlogWriter::~RawlogWriter() {
  try {
    close();
  } catch (...) {
  }
}

void RawlogWriter::write(const mrpt::serialization::CSerializable& object) {
  if (!archive_) throw core::Error(path_ + ": write after close");
  archive_->WriteObject(&object);
  ++count_;
}

std::string RawlogWriter::imagesDir() {
  const std::string d = defaultImagesDir(path_);
  fs::create_directories(d);
  return fs::absolute(d).string();
}

std::string RawlogWriter::imagesDirName() const {
  return fs::path(defaultImagesDir(path_)).filename().string();
}

void RawlogWriter::close() {
  archive_.reset();
  if (file_) file_->close();
  file_.reset();
}

}  // namespace orbis::io

namespace orbis::io {

namespace {

/** Loads an external image into memory (the object then carries its pixels). */
bool embedOne(mrpt::img::CImage& img, const std::string& where) {
  if (!img.isExternallyStored()) return false;
  const std::string file = img.getExternalStorageFileAbsolutePath();
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) throw core::InputError(file + ": image file missing (" + where + ")");
  mrpt::img::CImage loaded;
  if (!loaded.loadFromFile(file)) throw core::InputError(file + ": cannot read the image (" + where + ")");
  img = std::move(loaded);
  return true;
}

}  // namespace

EmbedResult embedImages(const std::string& in, const std::string& out) {
  std::error_code ec;
  if (fs::exists(out, ec) && fs::equivalent(in, out, ec)) throw core::InputError(out + ": the output must not be the input");
  EmbedResult r;
  try {
    RawlogReader reader(in);
    RawlogWriter writer(out);
    RawlogItem item;
    while (reader.next(item)) {
      const std::string where = in + ": object #" + std::to_string(item.object_index);
      if (item.observation) {
        if (auto st = std::dynamic_pointer_cast<mrpt::obs::CObservationStereoImages>(item.observation)) {
          r.images += embedOne(st->imageLeft, where);
          if (st->hasImageRight) r.images += embedOne(st->imageRight, where);
        } else if (auto im = std::dynamic_pointer_cast<mrpt::obs::CObservationImage>(item.observation)) {
          r.images += embedOne(im->image, where);
        }
        writer.write(*item.observation);
        ++r.objects;
      } else if (item.action) {
        ++r.actions_left_out;  // an observations-only log has no place for them
      }
    }
    writer.close();
  } catch (...) {
    fs::remove(out, ec);  // no half-embedded log that could pass for a good one
    throw;
  }
  return r;
}

}  // namespace orbis::io
