#pragma once
/// @file
/// Dot products of 7-bit codes of non-negative rows (histograms such as SHOT and SIFT), G(i, j) = sum_t q_i[t]
/// x_j[t] in 32-bit integers, with AVX-512 VNNI (four times the products per instruction of the float kernels in
/// row_dots.hpp). BruteForceIndex ranks its candidates by them when asked (BruteForceParams::quantized_ranking)
/// before it re-ranks the best with exact distances. The sums are integers, so every kernel, block size and thread
/// count gives the same products; codes_dots_scalar() is the reference.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#define C2F_CODE_DOTS_VNNI 1
#endif

namespace c2f::detail {

/// Codes are padded with zeros to a multiple of this many bytes per row.
inline constexpr std::size_t code_row_align = 64;
inline std::size_t code_row_bytes(std::size_t d) { return (d + code_row_align - 1) / code_row_align * code_row_align; }

/// The largest code: 7 bits, so that a code is a valid signed byte as well (the instruction multiplies unsigned
/// by signed bytes).
inline constexpr float code_max = 127.0f;

/// The scale that maps the largest value `top` to code_max (1 where it is <= 0: all values 0).
inline float code_scale(float top) { return top > 0.0f ? code_max / top : 1.0f; }

/// The code of one value: round(min(code_max, max(0, x * scale))), halves to even (the processor's rounding).
inline std::uint8_t code_of(float x, float scale) {
  return std::uint8_t(std::nearbyint(std::min(code_max, std::max(0.0f, x * scale))));
}

#ifdef C2F_CODE_DOTS_VNNI
/// The smallest and the largest of n finite values ({0, 0} for none).
__attribute__((target("avx512f"))) inline std::pair<float, float> min_max(const float* x, std::size_t n) {
  if (n == 0) return {0.0f, 0.0f};
  __m512 lo = _mm512_set1_ps(x[0]), hi = lo;
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m512 v = _mm512_loadu_ps(x + i);
    lo = _mm512_min_ps(lo, v);
    hi = _mm512_max_ps(hi, v);
  }
  const __mmask16 tail = __mmask16((1u << (n - i)) - 1u);
  const __m512 v = _mm512_mask_loadu_ps(lo, tail, x + i);  // lanes past the end keep lo (and hi below)
  lo = _mm512_min_ps(lo, v);
  hi = _mm512_max_ps(hi, _mm512_mask_loadu_ps(hi, tail, x + i));
  alignas(64) float l[16], h[16];
  _mm512_store_ps(l, lo);
  _mm512_store_ps(h, hi);
  return {*std::min_element(l, l + 16), *std::max_element(h, h + 16)};
}

/// Row `x` (d values >= 0) as codes (code_of), written to `out` (code_row_bytes(d) bytes, zero padded).
__attribute__((target("avx512f,avx512bw"))) inline void encode_row(const float* x, std::size_t d, float scale,
                                                                   std::uint8_t* out) {
  const __m512 s = _mm512_set1_ps(scale), zero = _mm512_setzero_ps(), top = _mm512_set1_ps(code_max);
  for (std::size_t t = 0; t < code_row_bytes(d); t += 16) {
    const __mmask16 m = t + 16 <= d ? __mmask16(0xffff) : t < d ? __mmask16((1u << (d - t)) - 1u) : __mmask16(0);
    const __m512 v = _mm512_min_ps(top, _mm512_max_ps(zero, _mm512_mul_ps(_mm512_maskz_loadu_ps(m, x + t), s)));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + t), _mm512_cvtepi32_epi8(_mm512_cvtps_epi32(v)));
  }
}
#else
inline std::pair<float, float> min_max(const float* x, std::size_t n) {
  if (n == 0) return {0.0f, 0.0f};
  const auto [lo, hi] = std::minmax_element(x, x + n);
  return {*lo, *hi};
}
inline void encode_row(const float* x, std::size_t d, float scale, std::uint8_t* out) {
  for (std::size_t t = 0; t < d; ++t) out[t] = code_of(x[t], scale);
  std::fill(out + d, out + code_row_bytes(d), std::uint8_t{0});
}
#endif

/// As encode_row() with scale = code_max / the largest value (1 where all are 0), which it returns.
inline float encode_row(const float* x, std::size_t d, std::uint8_t* out) {
  const float scale = code_scale(min_max(x, d).second);
  encode_row(x, d, scale, out);
  return scale;
}

/// G(i, j) for nq rows q and nx rows x of `bytes` codes each; g column-major nq x nx (g[j * nq + i]).
using CodeDots = void (*)(const std::uint8_t* q, std::size_t nq, const std::uint8_t* x, std::size_t nx,
                          std::size_t bytes, std::int32_t* g);

inline void code_dots_scalar(const std::uint8_t* q, std::size_t nq, const std::uint8_t* x, std::size_t nx,
                             std::size_t bytes, std::int32_t* g) {
  for (std::size_t j = 0; j < nx; ++j)
    for (std::size_t i = 0; i < nq; ++i) {
      std::int32_t s = 0;
      for (std::size_t t = 0; t < bytes; ++t) s += std::int32_t(q[i * bytes + t]) * std::int32_t(x[j * bytes + t]);
      g[j * nq + i] = s;
    }
}

#ifdef C2F_CODE_DOTS_VNNI
/// The sum of a vector's 16 lanes (through memory: GCC 12's extracts and _mm512_reduce_add_epi32 trip
/// -Wuninitialized in its own header).
__attribute__((target("avx512f"))) inline std::int32_t lanes_sum_epi32(__m512i v) {
  alignas(64) std::int32_t lanes[16];
  _mm512_store_si512(lanes, v);
  std::int32_t s = 0;
  for (std::int32_t x : lanes) s += x;
  return s;
}

/// A x B products of rows q and x (`bytes` a multiple of 64), written to g(a, b) = g[b * ld + a].
template <int A, int B>
__attribute__((target("avx512f,avx512bw,avx512vnni"))) inline void code_dots_block_vnni(
    const std::uint8_t* q, const std::uint8_t* x, std::size_t bytes, std::int32_t* g, std::size_t ld) {
  __m512i acc[A][B];
  for (int a = 0; a < A; ++a)
    for (int b = 0; b < B; ++b) acc[a][b] = _mm512_setzero_si512();
  for (std::size_t t = 0; t < bytes; t += 64) {
    __m512i qa[A];
    for (int a = 0; a < A; ++a) qa[a] = _mm512_loadu_si512(q + std::size_t(a) * bytes + t);
    for (int b = 0; b < B; ++b) {
      const __m512i xb = _mm512_loadu_si512(x + std::size_t(b) * bytes + t);
      for (int a = 0; a < A; ++a) acc[a][b] = _mm512_dpbusd_epi32(acc[a][b], qa[a], xb);
    }
  }
  for (int a = 0; a < A; ++a)
    for (int b = 0; b < B; ++b) g[std::size_t(b) * ld + std::size_t(a)] = lanes_sum_epi32(acc[a][b]);
}

/// Rows of x 32 at a time, each chunk meeting every query before the next (as row_dots_chunked).
__attribute__((target("avx512f,avx512bw,avx512vnni"))) inline void code_dots_vnni(const std::uint8_t* q, std::size_t nq,
                                                                                  const std::uint8_t* x, std::size_t nx,
                                                                                  std::size_t bytes, std::int32_t* g) {
  constexpr std::size_t chunk = 32;
  for (std::size_t j0 = 0; j0 < nx; j0 += chunk) {
    const std::size_t j1 = std::min(nx, j0 + chunk);
    std::size_t i = 0;
    for (; i + 4 <= nq; i += 4) {
      std::size_t j = j0;
      for (; j + 4 <= j1; j += 4) code_dots_block_vnni<4, 4>(q + i * bytes, x + j * bytes, bytes, g + j * nq + i, nq);
      for (; j < j1; ++j) code_dots_block_vnni<4, 1>(q + i * bytes, x + j * bytes, bytes, g + j * nq + i, nq);
    }
    for (; i < nq; ++i)
      for (std::size_t j = j0; j < j1; ++j)
        code_dots_block_vnni<1, 1>(q + i * bytes, x + j * bytes, bytes, g + j * nq + i, nq);
  }
}
#endif

/// The VNNI kernel where this processor has it, else nullptr (BruteForceIndex then ranks by float products).
inline CodeDots code_dots_for_this_cpu() {
#ifdef C2F_CODE_DOTS_VNNI
  static const CodeDots fn = [] {
    __builtin_cpu_init();
    const bool vnni =
        __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vnni");
    return vnni ? CodeDots(&code_dots_vnni) : CodeDots(nullptr);
  }();
  return fn;
#else
  return nullptr;
#endif
}

}  // namespace c2f::detail
