#include "orbis/core/Binary.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "orbis/core/Error.h"

namespace orbis::core {

void writeFileAtomically(const std::string& path, const std::vector<const std::string*>& chunks, const std::string& what) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  if (target.has_parent_path()) fs::create_directories(target.parent_path());
  const std::string tmp = path + ".part";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(path + ": cannot write " + what);
    for (const std::string* c : chunks) out.write(c->data(), static_cast<std::streamsize>(c->size()));
    out.close();
    if (!out) {
      std::error_code ec;
      fs::remove(tmp, ec);
      throw Error(path + ": writing " + what + " failed (disk full?)");
    }
  }
  std::error_code ec;
  fs::rename(tmp, target, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove(tmp, ec);
    throw Error(path + ": cannot put " + what + " in place (" + why + ")");
  }
}

static_assert(sizeof(double) == 8 && sizeof(float) == 4, "IEEE-754 floats expected");

uint64_t fnv1a64(const void* data, size_t size, uint64_t h) {
  const auto* b = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) {
    h ^= b[i];
    h *= 0x100000001b3ULL;
  }
  return h;
}

std::string checksummedHeader(const char* magic, uint32_t version, uint32_t count, const std::string& payload) {
  BinaryWriter h;
  h.raw(magic, 8);
  h.u32(version);
  h.u32(count);
  h.u64(payload.size());
  h.u64(fnv1a64(payload.data(), payload.size()));
  return h.bytes();
}

std::string hex64(uint64_t v) {
  char s[17];
  std::snprintf(s, sizeof s, "%016llx", static_cast<unsigned long long>(v));
  return s;
}

void BinaryReader::fail(const std::string& message) const {
  throw InputError(what_ + ": " + message + " at byte " + std::to_string(offset()));
}

void BinaryReader::raw(void* out, size_t n, const char* field) {
  if (n > n_ - pos_)
    fail(std::string("truncated: ") + std::to_string(n) + " bytes of " + field + " wanted, " + std::to_string(n_ - pos_) + " left");
  std::memcpy(out, p_ + pos_, n);
  pos_ += n;
}

bool BinaryReader::boolean(const char* field) {
  const uint8_t v = u8(field);
  if (v > 1) fail(std::string("corrupt ") + field + " (" + std::to_string(v) + ", expected 0 or 1)");
  return v == 1;
}

size_t BinaryReader::count(const char* field, size_t min_item_bytes) {
  const uint64_t c = u64(field);
  if (min_item_bytes > 0 && c > (n_ - pos_) / min_item_bytes)
    fail(std::string("corrupt count of ") + field + " (" + std::to_string(c) + " items cannot fit in the " +
         std::to_string(n_ - pos_) + " bytes left)");
  return static_cast<size_t>(c);
}

std::string BinaryReader::str(const char* field) {
  const size_t n = count(field, 1);
  std::string s(n, '\0');
  raw(s.data(), n, field);
  return s;
}

Eigen::Vector3d BinaryReader::vec3(const char* field) {
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) v[i] = f64(field);
  return v;
}

Eigen::Matrix3d BinaryReader::mat3(const char* field) {
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = f64(field);
  return m;
}

Eigen::Isometry3d BinaryReader::pose(const char* field) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = f64(field);
  if (!T.matrix().allFinite()) fail(std::string("corrupt ") + field + " (not finite)");
  return T;
}

BinaryReader BinaryReader::sub(size_t n, const std::string& what) {
  if (n > n_ - pos_) fail("truncated: a section of " + std::to_string(n) + " bytes with " + std::to_string(n_ - pos_) + " left");
  BinaryReader r(p_ + pos_, n, what, base_ + pos_);
  pos_ += n;
  return r;
}

}  // namespace orbis::core
