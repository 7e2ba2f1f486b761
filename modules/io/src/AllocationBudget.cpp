#include "orbis/io/AllocationBudget.h"

#include <cstdint>
#include <cstdlib>
#include <new>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define ORBIS_ALLOCATION_BUDGET 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define ORBIS_ALLOCATION_BUDGET 0
#endif
#endif
#ifndef ORBIS_ALLOCATION_BUDGET
#define ORBIS_ALLOCATION_BUDGET 1
#endif

namespace orbis::io {
namespace {
thread_local AllocationBudget* t_budget = nullptr;
}  // namespace

AllocationBudget::AllocationBudget(std::size_t single_bytes, std::size_t total_bytes)
    : single_(single_bytes), total_(total_bytes), outer_(t_budget) {
  t_budget = this;
}

AllocationBudget::~AllocationBudget() { t_budget = outer_; }

bool AllocationBudget::take(std::size_t bytes) noexcept {
  if (bytes > single_ || bytes > total_ - used_) return false;
  used_ += bytes;
  return outer_ ? outer_->take(bytes) : true;
}

bool AllocationBudget::allow(std::size_t bytes) noexcept { return !t_budget || t_budget->take(bytes); }

bool AllocationBudget::enforced() noexcept { return ORBIS_ALLOCATION_BUDGET != 0; }

}  // namespace orbis::io

#if ORBIS_ALLOCATION_BUDGET
// The replaceable allocation functions (C++17 [new.delete]): malloc and free, as libstdc++'s own,
// with the budget test in front. Linked in with RawlogReader, so they replace the program's.
namespace {
void* allocate(std::size_t n) {
  if (orbis::io::t_budget && !orbis::io::t_budget->take(n)) throw std::bad_alloc();
  for (;;) {
    if (void* p = std::malloc(n ? n : 1)) return p;
    std::new_handler h = std::get_new_handler();
    if (!h) throw std::bad_alloc();
    h();
  }
}
void* allocateNoThrow(std::size_t n) noexcept {
  try {
    return allocate(n);
  } catch (...) {
    return nullptr;
  }
}
}  // namespace

void* operator new(std::size_t n) { return allocate(n); }
void* operator new[](std::size_t n) { return allocate(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return allocateNoThrow(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return allocateNoThrow(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
#endif

// MRPT's aligned containers (CMatrixDynamic, CVectorDynamic, ...) allocate through
// mrpt::aligned_malloc, which calls aligned_alloc and writes to what it returns without a null
// check: a corrupt matrix size in a rawlog then writes through null (SIGSEGV) once the address
// space cap makes aligned_alloc fail. This definition in the executable interposes MRPT's
// (libmrpt-core exports it with default visibility, and the other MRPT libraries call it through
// the PLT): the same rounding of the size to the alignment, the budget test, and std::bad_alloc
// instead of a null pointer. mrpt::aligned_free is MRPT's own (free()), which matches
// aligned_alloc. Kept under sanitizers too: their allocators return null when told to
// (allocator_may_return_null), and the harness must see the bad_alloc the program sees.
namespace mrpt {
void* aligned_malloc(size_t size, size_t alignment) {
  if (alignment == 0) alignment = alignof(std::max_align_t);
  if (size % alignment != 0) {
    if (size > SIZE_MAX - alignment) throw std::bad_alloc();
    size = (size / alignment + 1) * alignment;
  }
  if (size == 0) size = alignment;
#if ORBIS_ALLOCATION_BUDGET
  if (orbis::io::t_budget && !orbis::io::t_budget->take(size)) throw std::bad_alloc();
#endif
  void* p = ::aligned_alloc(alignment, size);
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace mrpt
