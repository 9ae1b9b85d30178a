#pragma once
/// @file
/// A point cloud that owns a 3-D nearest-neighbour index over its points.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <memory>
#include <utility>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/kdtree_index.hpp"

namespace c2f {

/// Points with optional unit normals and a 3-D index over the points: the target of ICP, the model
/// and the scene segment of verification. The data lives on the heap, so moving the cloud keeps the
/// index valid.
template <class Index = KdTreeIndex>
class IndexedCloud {
 public:
  C2F_STATIC_ASSERT_INDEX(Index);
  IndexedCloud() = default;

  /// @param points  3 x N points [m]
  /// @param normals 3 x N normals (normalised here), or empty for point-to-point only
  /// @throws c2f::invalid_argument when N == 0, sizes differ, a value is NaN/inf or a normal is zero
  explicit IndexedCloud(Eigen::Matrix3Xf points, Eigen::Matrix3Xf normals = Eigen::Matrix3Xf())
      : data_(std::make_unique<Data>()) {
    const char* fn = "IndexedCloud: ";
    detail::require(points.cols() > 0, fn, "the cloud has no points");
    detail::require(points.allFinite(), fn, "a point is NaN or infinite");
    detail::require(normals.cols() == 0 || normals.cols() == points.cols(), fn, "points has ", points.cols(),
                    " columns but normals has ", normals.cols());
    for (Eigen::Index i = 0; i < normals.cols(); ++i) {
      const float len = normals.col(i).norm();
      detail::require(std::isfinite(len) && len > 1e-6f, fn, "normal ", i, " is zero, NaN or infinite");
      normals.col(i) /= len;
    }
    data_->points = std::move(points);
    data_->normals = std::move(normals);
    data_->box = Eigen::AlignedBox3f(data_->points.rowwise().minCoeff(), data_->points.rowwise().maxCoeff());
    data_->index = Index(make_view(data_->points));
  }
  /// From a cloud with normals.
  explicit IndexedCloud(const PointNormalCloud& cloud) : IndexedCloud(cloud.points, cloud.normals) {}

  std::size_t size() const { return data_ ? std::size_t(data_->points.cols()) : 0; }
  bool has_normals() const { return data_ && data_->normals.cols() > 0; }
  const Eigen::Matrix3Xf& points() const { return data_->points; }
  const Eigen::Matrix3Xf& normals() const { return data_->normals; }
  const Index& index() const { return data_->index; }
  /// Axis-aligned bounding box of the points, in their frame.
  const Eigen::AlignedBox3f& box() const { return data_->box; }

 private:
  struct Data {
    Eigen::Matrix3Xf points, normals;
    Eigen::AlignedBox3f box;
    Index index;
  };
  std::unique_ptr<Data> data_;
};

/// Mean distance from each of `queries` to its nearest point of `cloud` [m] (0 without queries): ADD-S, and how
/// far a turned shape lies from itself.
template <class Index>
double mean_nearest_distance(const IndexedCloud<Index>& cloud, const Eigen::Matrix3Xf& queries) {
  double sum = 0.0;
  for (Eigen::Index i = 0; i < queries.cols(); ++i) {
    std::size_t idx = 0;
    float sq = 0.0f;
    if (traits::knn_search(cloud.index(), queries.col(i).data(), 1, &idx, &sq) == 1) sum += std::sqrt(double(sq));
  }
  return queries.cols() ? sum / double(queries.cols()) : 0.0;
}

}  // namespace c2f
