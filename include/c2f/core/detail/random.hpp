#pragma once
/// @file
/// A small counter-based random generator: stream i of seed s is the same whatever thread draws it,
/// which is what makes randomised stages give one result for any thread count.

#include <cstddef>
#include <cstdint>

namespace c2f::detail {

/// SplitMix64 (Steele, Lea, Flood 2014): a fast generator of 64-bit values.
class SplitMix64 {
 public:
  explicit SplitMix64(std::uint64_t seed) : state_(seed) {}
  /// The generator of stream `stream` of `seed`.
  SplitMix64(std::uint64_t seed, std::uint64_t stream) : state_(seed ^ (stream * 0xD1B54A32D192ED03ull)) { next(); }

  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  /// Uniform integer in [0, n), n > 0 (multiply-shift on 32 bits for n < 2^32, bias below n / 2^32).
  std::size_t below(std::size_t n) {
    if (n <= 0xFFFFFFFFull) return std::size_t(((next() >> 32) * std::uint64_t(n)) >> 32);
    return std::size_t(next() % n);
  }
  /// Uniform double in [0, 1).
  double uniform() { return double(next() >> 11) * 0x1.0p-53; }

 private:
  std::uint64_t state_;
};

}  // namespace c2f::detail
