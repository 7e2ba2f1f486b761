/** \file AllocationBudget.h
 * A bound on what one thread may allocate (through operator new) while it is set: MRPT's
 * deserialiser trusts the element counts and string lengths it reads, so a corrupt length field
 * in a small file asks for gigabytes before the read fails. RawlogReader sets a budget derived
 * from the bytes the file can still hold while it reads each object; an allocation beyond it
 * throws std::bad_alloc (reported as a corrupt object) before any memory is taken.
 *
 * The program's operator new / delete are replaced (io/src/AllocationBudget.cpp) to check it:
 * one thread-local test per allocation when no budget is set. Not built under AddressSanitizer,
 * whose own allocator must stay in place (the address-space cap of the orbis program remains).
 */
#pragma once

#include <cstddef>

namespace orbis::io {

class AllocationBudget {
 public:
  /** `single_bytes`: the largest one allocation; `total_bytes`: all allocations together (frees
   * not subtracted), both while this object lives on this thread. */
  AllocationBudget(std::size_t single_bytes, std::size_t total_bytes);
  ~AllocationBudget();
  AllocationBudget(const AllocationBudget&) = delete;
  AllocationBudget& operator=(const AllocationBudget&) = delete;

  /** False when `bytes` would exceed the budget (then nothing is counted). */
  bool take(std::size_t bytes) noexcept;
  /** Takes `bytes` from this thread's current budget: false when that would exceed it (true
   * when no budget is set). For an allocator other than the program's replaced operator new
   * (the fuzz harness's, under AddressSanitizer) to apply the same bound. */
  static bool allow(std::size_t bytes) noexcept;
  /** Whether the program's operator new checks the budget in this build (false under
   * AddressSanitizer). */
  static bool enforced() noexcept;

 private:
  std::size_t single_, total_, used_ = 0;
  AllocationBudget* outer_;
};

}  // namespace orbis::io
