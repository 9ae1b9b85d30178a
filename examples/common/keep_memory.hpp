#pragma once
/// @file
/// Programs that recognise scene after scene: keep freed memory in the process for the next scene.
///
/// glibc returns large freed blocks to the kernel (blocks above the mmap threshold are unmapped, the top
/// of the heap is trimmed), so every scene's big buffers (integral images, SHOT neighbourhoods, the
/// descriptor products) start again as fresh pages, one page fault per 4 KB. On the 2-core VM of
/// docs/benchmarks.md that cost about 45 ms per milk scene (5,000 faults), most of it inside the normals.
/// This raises both thresholds once at start-up: the memory a scene needed stays the process's, as a
/// long-running recogniser wants. Only c2f's programs call it; the library never changes the allocator.

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace c2f::workflow {

/// Keeps freed memory for reuse (glibc: mmap threshold at its maximum, 32 MB on 64-bit, and no trimming
/// below 1 GB); does nothing with another C library.
inline void keep_freed_memory() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);
  mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);
#endif
}

}  // namespace c2f::workflow
