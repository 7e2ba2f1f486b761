/** \file Binary.h
 * Little-endian binary serialisation for Orbis's own files (the .orbismap map file): a writer
 * that appends to a byte buffer and a bounds-checked reader that throws core::InputError naming
 * the file, the byte offset and what it was reading when the data runs out or makes no sense,
 * so a truncated or corrupt file is refused with a clear message instead of being half-read.
 * Also the FNV-1a 64-bit hash used as the files' checksum and as the vocabulary's fingerprint.
 */
#pragma once

#include <Eigen/Geometry>

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace orbis::core {

/** Writes `chunks` one after another to `path` through `path.part` and a rename, so a reader
 * never sees half a file (and a failed write leaves the old one). core::Error naming the file
 * and `what` ("the map file") when it cannot be written or put in place. */
void writeFileAtomically(const std::string& path, const std::vector<const std::string*>& chunks, const std::string& what);

/** FNV-1a, 64 bits, continued from `h` (chain calls to hash several buffers). */
uint64_t fnv1a64(const void* data, size_t size, uint64_t h = 0xcbf29ce484222325ULL);
/** 16 lowercase hex digits. */
std::string hex64(uint64_t v);

/** The 32-byte header of Orbis's checksummed files (.orbismap, .appmap): `magic` (its first 8 bytes), the
 * format version and a count (u32 each), the payload's size and its FNV-1a checksum (u64 each),
 * little-endian. */
std::string checksummedHeader(const char* magic, uint32_t version, uint32_t count, const std::string& payload);

class BinaryWriter {
 public:
  void u8(uint8_t v) { raw(&v, 1); }
  void u32(uint32_t v) { raw(&v, 4); }
  void u64(uint64_t v) { raw(&v, 8); }
  void i32(int32_t v) { raw(&v, 4); }
  void i64(int64_t v) { raw(&v, 8); }
  void f32(float v) { raw(&v, 4); }
  void f64(double v) { raw(&v, 8); }
  void boolean(bool v) { u8(v ? 1 : 0); }
  void str(const std::string& s) {
    u64(s.size());
    raw(s.data(), s.size());
  }
  void vec3(const Eigen::Vector3d& v) {
    for (int i = 0; i < 3; ++i) f64(v[i]);
  }
  void mat3(const Eigen::Matrix3d& m) {
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) f64(m(r, c));
  }
  /** The 3x4 top of the matrix (rotation and translation). */
  void pose(const Eigen::Isometry3d& T) {
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) f64(T.matrix()(r, c));
  }
  void raw(const void* p, size_t n) {
    const auto* b = static_cast<const char*>(p);
    buf_.append(b, n);
  }
  const std::string& bytes() const { return buf_; }
  std::string& bytes() { return buf_; }
  size_t size() const { return buf_.size(); }

 private:
  std::string buf_;
};

class BinaryReader {
 public:
  /** `what`: the file (or part) for error messages; `base`: the offset of `data` in the file. */
  BinaryReader(const char* data, size_t size, std::string what, size_t base = 0)
      : p_(data), n_(size), what_(std::move(what)), base_(base) {}
  uint8_t u8(const char* field) { return get<uint8_t>(field); }
  uint32_t u32(const char* field) { return get<uint32_t>(field); }
  uint64_t u64(const char* field) { return get<uint64_t>(field); }
  int32_t i32(const char* field) { return get<int32_t>(field); }
  int64_t i64(const char* field) { return get<int64_t>(field); }
  float f32(const char* field) { return get<float>(field); }
  double f64(const char* field) { return get<double>(field); }
  bool boolean(const char* field);
  std::string str(const char* field);
  Eigen::Vector3d vec3(const char* field);
  Eigen::Matrix3d mat3(const char* field);
  Eigen::Isometry3d pose(const char* field);
  /** A count of items of at least `min_item_bytes` each: refused when the rest of the data cannot
   * hold that many (a corrupt count would otherwise allocate without bound). */
  size_t count(const char* field, size_t min_item_bytes = 1);
  void raw(void* out, size_t n, const char* field);
  /** A reader over the next `n` bytes (a section); this reader skips them. */
  BinaryReader sub(size_t n, const std::string& what);
  size_t remaining() const { return n_ - pos_; }
  size_t offset() const { return base_ + pos_; }
  bool atEnd() const { return pos_ == n_; }
  /** core::InputError "<what>: <message> at byte <offset>". */
  [[noreturn]] void fail(const std::string& message) const;

 private:
  template <class T>
  T get(const char* field) {
    T v;
    raw(&v, sizeof(T), field);
    return v;
  }
  const char* p_;
  size_t n_, pos_ = 0;
  std::string what_;
  size_t base_;
};

}  // namespace orbis::core
