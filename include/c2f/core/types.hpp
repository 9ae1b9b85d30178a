#pragma once
/// @file
/// Shared value types of c2f.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <thread>
#include <vector>

namespace c2f {

/// Row-major descriptor matrix: one descriptor per row (N x D), the layout every index reads.
using DescriptorMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// Non-owning view of N x D row-major descriptors (the data must outlive the view).
using DescriptorView = Eigen::Map<const DescriptorMatrix>;

/// Marks "no entry" in index outputs that found fewer than k neighbours.
inline constexpr std::size_t invalid_index = std::numeric_limits<std::size_t>::max();

/// A cloud of points with one normal per point (both 3 x N, metres / unit vectors).
struct PointNormalCloud {
  Eigen::Matrix3Xf points;   ///< 3 x N positions [m]
  Eigen::Matrix3Xf normals;  ///< 3 x N unit normals (same frame as points)
};

/// The points (and their normals) at `indices`, in that order.
inline PointNormalCloud select_points(const PointNormalCloud& cloud, const std::vector<std::size_t>& indices) {
  PointNormalCloud out;
  out.points.resize(3, Eigen::Index(indices.size()));
  out.normals.resize(3, Eigen::Index(indices.size()));
  for (std::size_t k = 0; k < indices.size(); ++k) {
    out.points.col(Eigen::Index(k)) = cloud.points.col(Eigen::Index(indices[k]));
    out.normals.col(Eigen::Index(k)) = cloud.normals.col(Eigen::Index(indices[k]));
  }
  return out;
}

/// Makes a DescriptorView of a contiguous row-major matrix or of a 3 x N column-major point matrix
/// (whose memory is the same as N x 3 row-major).
inline DescriptorView make_view(const DescriptorMatrix& m) { return {m.data(), m.rows(), m.cols()}; }
inline DescriptorView make_view(const Eigen::Matrix3Xf& points) { return {points.data(), points.cols(), 3}; }

/// Number of threads to use: `requested`, or the hardware concurrency when it is 0.
inline std::size_t resolve_threads(std::size_t requested) {
  if (requested != 0) return requested;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : hw;
}
}  // namespace c2f
