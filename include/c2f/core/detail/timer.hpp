#pragma once
/// @file
/// Wall-clock stage timings, in milliseconds.

#include <chrono>

namespace c2f::detail {

using Clock = std::chrono::steady_clock;

/// Milliseconds since t0.
inline double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

}  // namespace c2f::detail
