#pragma once
/// @file
/// A hint to back a large buffer with transparent huge pages before its first write.

#include <cstddef>
#include <cstdint>
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace c2f::detail {

/// Advises Linux to back the whole pages inside [p, p + len) with transparent huge pages (madvise MADV_HUGEPAGE),
/// for a buffer of 2 MB or more before its first write: that write then takes a page fault per 2 MB instead of one
/// per page. Where the kernel's THP mode is "madvise" only advised memory gets huge pages; under "always" the hint
/// changes nothing. Smaller buffers are left alone. A hint: elsewhere, or if refused, nothing changes.
inline void advise_huge_pages([[maybe_unused]] void* p, [[maybe_unused]] std::size_t len) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (len < (std::size_t(2) << 20)) return;
  const long page_size = ::sysconf(_SC_PAGESIZE);
  const auto page = std::uintptr_t(page_size > 0 ? page_size : 4096);
  const auto begin = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t first = (begin + page - 1) / page * page, end = (begin + len) / page * page;
  if (end > first) ::madvise(reinterpret_cast<void*>(first), end - first, MADV_HUGEPAGE);
#endif
}

}  // namespace c2f::detail
