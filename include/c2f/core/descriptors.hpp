#pragma once
/// @file
/// Copying any feature container into the row-major matrix that indices read.

#include <algorithm>
#include <cstddef>

#include "c2f/core/error.hpp"
#include "c2f/core/traits.hpp"
#include "c2f/core/types.hpp"

namespace c2f {

/// Copies descriptors into an N x D row-major matrix.
/// @param where      the calling function, for error messages
/// @param expect_dim required dimension, or 0 for any
/// @throws c2f::invalid_argument when a value is NaN or infinite, or the dimension is not expect_dim
template <class Features>
DescriptorMatrix copy_descriptors(const Features& features, const char* where, std::size_t expect_dim = 0) {
  static_assert(traits::is_features_v<Features>, "c2f: descriptors need c2f::traits::feature_traits");
  const std::size_t n = traits::num_features(features), d = traits::feature_dim(features);
  detail::require(n == 0 || expect_dim == 0 || d == expect_dim, where, ": descriptors have dimension ", d, " but ",
                  expect_dim, " is expected");
  DescriptorMatrix m(Eigen::Index(n), Eigen::Index(n == 0 && expect_dim ? expect_dim : d));
  for (std::size_t i = 0; i < n; ++i) {
    const float* row = traits::feature_row(features, i);
    detail::require(detail::all_finite(row, d), where, ": descriptor ", i, " has a NaN or infinite value");
    std::copy(row, row + d, m.row(Eigen::Index(i)).data());
  }
  return m;
}

}  // namespace c2f
