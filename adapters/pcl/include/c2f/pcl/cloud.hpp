#pragma once
/// @file
/// c2f traits for pcl::PointCloud<PointT> (any PCL point type with x, y, z; with normals when the type
/// has normal_x/y/z), and the copy of a cloud's finite points that c2f's algorithms and indices read:
/// NaN points (invalid depth in an organized cloud) are skipped, never fed to an index.
/// Names live in c2f::pcl_adapter, never in pcl::.

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <string>
#include <type_traits>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/traits.hpp"
#include "c2f/core/types.hpp"

namespace c2f::traits {

/// pcl::PointCloud of a point type without normals: points only. NaN points are returned as they are;
/// use pcl_adapter::finite_points() before indexing.
template <class PointT>
struct cloud_traits<::pcl::PointCloud<PointT>,
                    std::enable_if_t<::pcl::traits::has_xyz_v<PointT> && !::pcl::traits::has_normal_v<PointT>>> {
  static std::size_t size(const ::pcl::PointCloud<PointT>& c) { return c.size(); }
  static Eigen::Vector3f point(const ::pcl::PointCloud<PointT>& c, std::size_t i) { return c[i].getVector3fMap(); }
};

/// pcl::PointCloud of a point type with normals.
template <class PointT>
struct cloud_traits<::pcl::PointCloud<PointT>,
                    std::enable_if_t<::pcl::traits::has_xyz_v<PointT>&& ::pcl::traits::has_normal_v<PointT>>> {
  static std::size_t size(const ::pcl::PointCloud<PointT>& c) { return c.size(); }
  static Eigen::Vector3f point(const ::pcl::PointCloud<PointT>& c, std::size_t i) { return c[i].getVector3fMap(); }
  static Eigen::Vector3f normal(const ::pcl::PointCloud<PointT>& c, std::size_t i) {
    return c[i].getNormalVector3fMap();
  }
};

}  // namespace c2f::traits

namespace c2f::pcl_adapter {

/// The finite points of a cloud as 3 x N, with the index of each in the original cloud.
struct FinitePoints {
  Eigen::Matrix3Xf points;         ///< 3 x N finite points [m]
  std::vector<std::size_t> index;  ///< index of column i in the original cloud
};

/// The largest coordinate magnitude c2f accepts: its voxel grids, octrees and hash grids key cells by
/// integer coordinates, which a point at 1e30 (a corrupt file) would overflow.
inline constexpr float max_coordinate = 1e6f;

/// Refuses a cloud with a finite point farther than max_coordinate along an axis, naming the first one.
/// @throws c2f::invalid_argument naming `what`, the point and its coordinates
template <class PointT>
void check_coordinates(const ::pcl::PointCloud<PointT>& cloud, const std::string& what) {
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const auto& p = cloud[i];
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z) &&
        (std::abs(p.x) > max_coordinate || std::abs(p.y) > max_coordinate || std::abs(p.z) > max_coordinate))
      detail::throw_invalid(what, ": point ", i, " at (", p.x, ", ", p.y, ", ", p.z, ") lies beyond +-", max_coordinate,
                            " units, more than c2f's grids can key (a corrupt file?)");
  }
}

/// Copies the finite points of any PCL cloud with x, y, z.
/// @throws c2f::invalid_argument when `what` has no finite point (empty, or only NaNs), or a point lies
///         beyond max_coordinate
template <class PointT>
FinitePoints finite_points(const ::pcl::PointCloud<PointT>& cloud, const char* what = "cloud") {
  static_assert(::pcl::traits::has_xyz_v<PointT>, "c2f::pcl_adapter: the point type needs x, y, z");
  FinitePoints f;
  f.index.reserve(cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (std::isfinite(cloud[i].x) && std::isfinite(cloud[i].y) && std::isfinite(cloud[i].z)) f.index.push_back(i);
  detail::require(!f.index.empty(), what, " has no finite point (", cloud.size(), " points, all NaN or none)");
  check_coordinates(cloud, what);
  f.points.resize(3, Eigen::Index(f.index.size()));
  for (std::size_t k = 0; k < f.index.size(); ++k) f.points.col(Eigen::Index(k)) = cloud[f.index[k]].getVector3fMap();
  return f;
}

}  // namespace c2f::pcl_adapter
