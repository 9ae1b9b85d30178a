#pragma once
/// @file
/// Errors thrown by c2f. A broken contract is a debug assert; invalid input at the API boundary
/// throws c2f::invalid_argument naming the argument; expected algorithmic outcomes are result flags.

#include <cmath>
#include <cstddef>
#include <sstream>
#include <stdexcept>
#include <string>

namespace c2f {

/// Thrown when input at an API boundary is invalid (size or dimension mismatch, k == 0, NaN where
/// none is allowed, corrupt file). The message names the function and the argument.
class invalid_argument : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

namespace detail {

template <class... Parts>
[[noreturn]] inline void throw_invalid(const Parts&... parts) {
  std::ostringstream os;
  (os << ... << parts);
  throw c2f::invalid_argument(os.str());
}

/// Throws c2f::invalid_argument with the concatenated message when `ok` is false.
template <class... Parts>
inline void require(bool ok, const Parts&... parts) {
  if (!ok) throw_invalid(parts...);
}

/// True when all n values at p are finite.
inline bool all_finite(const float* p, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(p[i])) return false;
  return true;
}

}  // namespace detail
}  // namespace c2f
