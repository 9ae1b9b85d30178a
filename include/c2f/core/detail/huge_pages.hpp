#pragma once
/// @file
/// A hint to back a large buffer with transparent huge pages before its first write.

#include <cstddef>
#include <cstdint>
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace c2f::detail {

/// Advises Linux to back the whole 4 kB pages of [p, p + len) with transparent huge pages (madvise
/// MADV_HUGEPAGE; the kernel's default mode "madvise" grants them only so). Called on a buffer before its first
/// write, it then takes one page fault per 2 MB instead of 512. A hint: elsewhere, or if refused, nothing changes.
inline void advise_huge_pages([[maybe_unused]] void* p, [[maybe_unused]] std::size_t len) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  const auto begin = reinterpret_cast<std::uintptr_t>(p), page = std::uintptr_t(4096);
  const std::uintptr_t first = (begin + page - 1) & ~(page - 1), end = begin + len;
  if (end > first) ::madvise(reinterpret_cast<void*>(first), end - first, MADV_HUGEPAGE);
#endif
}

}  // namespace c2f::detail
