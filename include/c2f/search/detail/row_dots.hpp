#pragma once
/// @file
/// Dot products of two blocks of rows, G(i, j) = q_i . x_j, compiled for AVX-512 and for AVX2 + FMA (GCC and Clang
/// on x86-64) beside whatever the including file is compiled for. BruteForceIndex ranks its candidates by them
/// before it re-ranks the best with exact distances. Eigen chooses its vector width from the compiler's flags, so in
/// a program built for generic x86-64 (every program that links Debian's PCL: docs/concepts.md) its matrix product
/// is SSE2 code; these kernels let such a program use the processor's wider vectors. Each product is summed in the
/// same order wherever it lies in the blocks (per lane over the row, the lanes added in a fixed order, then the
/// values past the last full vector), so on a given processor it does not depend on the block sizes or the thread
/// count; another processor's kernel rounds otherwise, and -ffast-math would let the compiler reorder the sums.
/// (Inline functions are compiled per file: a program should not mix files built with and without AVX2.)

#include <cmath>
#include <cstddef>

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#define C2F_ROW_DOTS_VARIANTS 1
#endif

namespace c2f::detail {

/// G(i, j) = q_i . x_j for nq rows q (row-major, d floats each) and nx rows x; G column-major nq x nx.
using RowDots = void (*)(const float* q, std::size_t nq, const float* x, std::size_t nx, std::size_t d, float* g);

#ifdef C2F_ROW_DOTS_VARIANTS
/// The sum of a vector's 16 lanes, in a fixed order.
/// (The zero-masked shuffles: GCC 12's unmasked ones trip -Wuninitialized in its own header.)
__attribute__((target("avx512f,fma"))) inline float lanes_sum_avx512(__m512 v) {
  const __mmask16 all = 0xffff;
  v = _mm512_add_ps(v, _mm512_maskz_shuffle_f32x4(all, v, v, 0x4e));  // 256-bit halves
  v = _mm512_add_ps(v, _mm512_maskz_shuffle_f32x4(all, v, v, 0xb1));  // 128-bit quarters
  v = _mm512_add_ps(v, _mm512_maskz_permute_ps(all, v, 0x4e));        // pairs of lanes
  v = _mm512_add_ps(v, _mm512_maskz_permute_ps(all, v, 0xb1));        // lanes
  return _mm512_cvtss_f32(v);
}

/// A x B products of rows q (A of them from q, stride d) and x (B from x), written to g(a, b) = g[b * ld + a].
template <int A, int B>
__attribute__((target("avx512f,fma"))) inline void row_dots_block_avx512(const float* q, const float* x, std::size_t d,
                                                                         float* g, std::size_t ld) {
  __m512 acc[A][B];
  for (int a = 0; a < A; ++a)
    for (int b = 0; b < B; ++b) acc[a][b] = _mm512_setzero_ps();
  std::size_t t = 0;
  for (; t + 16 <= d; t += 16) {
    __m512 qa[A];
    for (int a = 0; a < A; ++a) qa[a] = _mm512_loadu_ps(q + std::size_t(a) * d + t);
    for (int b = 0; b < B; ++b) {
      const __m512 xb = _mm512_loadu_ps(x + std::size_t(b) * d + t);
      for (int a = 0; a < A; ++a) acc[a][b] = _mm512_fmadd_ps(qa[a], xb, acc[a][b]);
    }
  }
  for (int a = 0; a < A; ++a)
    for (int b = 0; b < B; ++b) {
      float s = lanes_sum_avx512(acc[a][b]);
      for (std::size_t r = t; r < d; ++r)
        s = std::fma(q[std::size_t(a) * d + r], x[std::size_t(b) * d + r], s);  // fused, however it is vectorised
      g[std::size_t(b) * ld + std::size_t(a)] = s;
    }
}

/// The sum of a vector's 8 lanes, in a fixed order.
__attribute__((target("avx2,fma"))) inline float lanes_sum_avx2(__m256 v) {
  const __m128 h = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 p = _mm_add_ps(h, _mm_movehl_ps(h, h));
  return _mm_cvtss_f32(_mm_add_ss(p, _mm_shuffle_ps(p, p, 1)));
}

template <int A, int B>
__attribute__((target("avx2,fma"))) inline void row_dots_block_avx2(const float* q, const float* x, std::size_t d,
                                                                    float* g, std::size_t ld) {
  __m256 acc[A][B];
  for (int a = 0; a < A; ++a)
    for (int b = 0; b < B; ++b) acc[a][b] = _mm256_setzero_ps();
  std::size_t t = 0;
  for (; t + 8 <= d; t += 8) {
    __m256 qa[A];
    for (int a = 0; a < A; ++a) qa[a] = _mm256_loadu_ps(q + std::size_t(a) * d + t);
    for (int b = 0; b < B; ++b) {
      const __m256 xb = _mm256_loadu_ps(x + std::size_t(b) * d + t);
      for (int a = 0; a < A; ++a) acc[a][b] = _mm256_fmadd_ps(qa[a], xb, acc[a][b]);
    }
  }
  for (int a = 0; a < A; ++a)
    for (int b = 0; b < B; ++b) {
      float s = lanes_sum_avx2(acc[a][b]);
      for (std::size_t r = t; r < d; ++r)
        s = std::fma(q[std::size_t(a) * d + r], x[std::size_t(b) * d + r], s);  // fused, however it is vectorised
      g[std::size_t(b) * ld + std::size_t(a)] = s;
    }
}

/// Rows of x are taken `row_dots_chunk` at a time, and each chunk meets every query before the next is read: the
/// chunk stays in cache (32 rows of 1,344 floats are 172 KB) instead of being read from memory once per query group.
inline constexpr std::size_t row_dots_chunk = 32;

/// Every product through `Blocks::run<a, b>` (a x b rows per block, a in {A, 1}, b in {4, 1}); each block is one
/// call into its instruction set's kernel.
template <int A, class Blocks>
inline void row_dots_chunked(const float* q, std::size_t nq, const float* x, std::size_t nx, std::size_t d, float* g) {
  for (std::size_t j0 = 0; j0 < nx; j0 += row_dots_chunk) {
    const std::size_t j1 = nx - j0 < row_dots_chunk ? nx : j0 + row_dots_chunk;
    std::size_t i = 0;
    for (; i + A <= nq; i += A) {
      std::size_t j = j0;
      for (; j + 4 <= j1; j += 4) Blocks::template run<A, 4>(q + i * d, x + j * d, d, g + j * nq + i, nq);
      for (; j < j1; ++j) Blocks::template run<A, 1>(q + i * d, x + j * d, d, g + j * nq + i, nq);
    }
    for (; i < nq; ++i) {
      std::size_t j = j0;
      for (; j + 4 <= j1; j += 4) Blocks::template run<1, 4>(q + i * d, x + j * d, d, g + j * nq + i, nq);
      for (; j < j1; ++j) Blocks::template run<1, 1>(q + i * d, x + j * d, d, g + j * nq + i, nq);
    }
  }
}

struct RowDotsAvx512Blocks {
  template <int A, int B>
  static void run(const float* q, const float* x, std::size_t d, float* g, std::size_t ld) {
    row_dots_block_avx512<A, B>(q, x, d, g, ld);
  }
};
struct RowDotsAvx2Blocks {
  template <int A, int B>
  static void run(const float* q, const float* x, std::size_t d, float* g, std::size_t ld) {
    row_dots_block_avx2<A, B>(q, x, d, g, ld);
  }
};
inline void row_dots_avx512(const float* q, std::size_t nq, const float* x, std::size_t nx, std::size_t d, float* g) {
  row_dots_chunked<4, RowDotsAvx512Blocks>(q, nq, x, nx, d, g);
}
inline void row_dots_avx2(const float* q, std::size_t nq, const float* x, std::size_t nx, std::size_t d, float* g) {
  row_dots_chunked<2, RowDotsAvx2Blocks>(q, nq, x, nx, d, g);
}

/// The widest kernel this processor runs, or nullptr (then the caller's own product).
inline RowDots widest_row_dots() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("fma")) return &row_dots_avx512;
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return &row_dots_avx2;
  return nullptr;
}
#endif

#if defined(__SANITIZE_ADDRESS__)
#define C2F_ROW_DOTS_UNDER_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define C2F_ROW_DOTS_UNDER_ASAN 1
#endif
#endif

/// The kernel a file built for generic x86-64 uses instead of Eigen's product, or nullptr: where the file is
/// compiled with AVX2 enabled, Eigen's product is already as wide, and it is kept. Under AddressSanitizer Eigen's
/// product is kept too: its kernels are on the sanitizer build's ignorelist (cmake/sanitizer_ignorelist.txt), which
/// keeps the end-to-end tests' time in bounds, while these kernels would be checked at every load; their own test
/// calls them directly, checked.
inline RowDots row_dots_for_this_build() {
#if defined(C2F_ROW_DOTS_VARIANTS) && !defined(__AVX2__) && !defined(C2F_ROW_DOTS_UNDER_ASAN)
  static const RowDots fn = widest_row_dots();
  return fn;
#else
  return nullptr;
#endif
}

}  // namespace c2f::detail
