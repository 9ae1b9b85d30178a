#pragma once
/// @file
/// Reading point clouds through PCL (PCD: ascii, binary, binary_compressed; PLY), with clear errors.

#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>

#include <Eigen/Geometry>
#include <cstddef>
#include <filesystem>
#include <string>

#include "c2f/core/error.hpp"

namespace c2f::pcl_adapter {

/// A file's raw point record (every field, as stored) and its sensor pose.
struct CloudBlob {
  ::pcl::PCLPointCloud2 blob;
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  std::string path;

  /// True when the file has a field of this name.
  bool has_field(const std::string& name) const {
    for (const auto& f : blob.fields)
      if (f.name == name) return true;
    return false;
  }
  /// The points as PointT (fields PointT has but the file lacks stay default).
  template <class PointT>
  typename ::pcl::PointCloud<PointT>::Ptr to_cloud() const {
    typename ::pcl::PointCloud<PointT>::Ptr cloud(new ::pcl::PointCloud<PointT>);
    ::pcl::fromPCLPointCloud2(blob, *cloud);
    cloud->sensor_origin_ = origin;
    cloud->sensor_orientation_ = orientation;
    detail::require(!cloud->empty(), "'", path, "' has no points");
    return cloud;
  }
};

/// Reads a .pcd or .ply file without converting it, so that one read can give several point types.
/// @throws c2f::invalid_argument when the file is missing, unreadable, of another extension, empty, or has
///         no x, y, z
inline CloudBlob load_blob(const std::string& path) {
  namespace fs = std::filesystem;
  detail::require(fs::exists(path), "cannot read '", path, "': no such file");
  detail::require(fs::is_regular_file(path), "cannot read '", path, "': not a regular file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  CloudBlob b;
  b.path = path;
  int version = 0, rc = -1;
  if (ext == ".pcd") {
    ::pcl::PCDReader reader;
    rc = reader.read(path, b.blob, b.origin, b.orientation, version);
  } else if (ext == ".ply") {
    ::pcl::PLYReader reader;
    rc = reader.read(path, b.blob, b.origin, b.orientation, version);
  } else {
    detail::throw_invalid("cannot read '", path, "': expected a .pcd or .ply file");
  }
  detail::require(rc >= 0, "cannot read '", path, "': not a valid ", ext.substr(1), " file (PCL error ", rc, ")");
  // Refused here, before any conversion: converting an empty blob indexes an empty vector inside PCL's
  // header (pcl::fromPCLPointCloud2), undefined behaviour that UBSan reports.
  detail::require(std::size_t(b.blob.width) * b.blob.height > 0 && !b.blob.data.empty(), "'", path, "' has no points");
  detail::require(b.has_field("x") && b.has_field("y") && b.has_field("z"), "'", path, "' has no x, y, z fields");
  return b;
}

/// Loads a .pcd or .ply file into a cloud of PointT (fields PointT has but the file lacks stay default).
/// @throws c2f::invalid_argument as load_blob()
template <class PointT>
typename ::pcl::PointCloud<PointT>::Ptr load_cloud(const std::string& path) {
  return load_blob(path).template to_cloud<PointT>();
}

}  // namespace c2f::pcl_adapter
