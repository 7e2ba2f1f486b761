// Fuzzes the streaming rawlog reader: any byte string must read as observations or end with a
// RawlogError, never crash. Inputs go through a file because MRPT streams read files.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <string>

#include "TempFile.h"
#include "orbis/io/AllocationBudget.h"
#include "orbis/io/Rawlog.h"

// The program bounds MRPT's allocations by the bytes left in the file (io::AllocationBudget, a
// replaced operator new), which is off under AddressSanitizer. ASan's own operator new does not
// throw when its allocator returns null (allocator_may_return_null=1, max_allocation_size_mb):
// it aborts with "out of memory", so a corrupt length that the program refuses would end the
// fuzzer. This harness's operator new goes through malloc (still ASan's allocator, with its
// checks) and throws std::bad_alloc as the program's does, which the reader reports as a corrupt
// object. It also applies the reader's allocation budget (io::AllocationBudget::allow), as the
// program's operator new does: without it, millions of small allocations that the program stops
// at the budget (a corrupt particle count in a CPosePDFParticles) ran the harness into its RSS
// limit.
void* operator new(std::size_t n) {
  if (!orbis::io::AllocationBudget::allow(n)) throw std::bad_alloc();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return std::malloc(n ? n : 1); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return std::malloc(n ? n : 1); }
void* operator new(std::size_t n, std::align_val_t a) {
  const std::size_t al = static_cast<std::size_t>(a);
  if (void* p = std::aligned_alloc(al, (n + al - 1) / al * al)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = orbis::fuzz::tempPath(".rawlog");
  if (!orbis::fuzz::writeTemp(path, data, size)) return 0;
  try {
    orbis::io::RawlogReader reader(path);
    orbis::io::RawlogItem item;
    size_t n = 0;
    while (reader.next(item) && ++n < 100000) {
    }
  } catch (const orbis::core::InputError&) {
  }
  return 0;
}
