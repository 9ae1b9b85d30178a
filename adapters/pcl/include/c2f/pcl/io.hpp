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

/// Loads a .pcd or .ply file into a cloud of PointT (fields PointT has but the file lacks stay default).
/// @throws c2f::invalid_argument when the file is missing, unreadable, of another extension, or empty
template <class PointT>
typename ::pcl::PointCloud<PointT>::Ptr load_cloud(const std::string& path) {
  namespace fs = std::filesystem;
  detail::require(fs::exists(path), "cannot read '", path, "': no such file");
  detail::require(fs::is_regular_file(path), "cannot read '", path, "': not a regular file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  // Read the raw blob first: converting an empty blob to a typed cloud indexes an empty vector
  // inside PCL's header (pcl::fromPCLPointCloud2), undefined behaviour that UBSan reports.
  ::pcl::PCLPointCloud2 blob;
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  int version = 0, rc = -1;
  if (ext == ".pcd") {
    ::pcl::PCDReader reader;
    rc = reader.read(path, blob, origin, orientation, version);
  } else if (ext == ".ply") {
    ::pcl::PLYReader reader;
    rc = reader.read(path, blob, origin, orientation, version);
  } else {
    detail::throw_invalid("cannot read '", path, "': expected a .pcd or .ply file");
  }
  detail::require(rc >= 0, "cannot read '", path, "': not a valid ", ext.substr(1), " file (PCL error ", rc, ")");
  detail::require(std::size_t(blob.width) * blob.height > 0 && !blob.data.empty(), "'", path, "' has no points");
  bool has_xyz[3] = {false, false, false};
  for (const auto& f : blob.fields)
    for (int k = 0; k < 3; ++k)
      if (f.name == std::string(1, char('x' + k))) has_xyz[k] = true;
  detail::require(has_xyz[0] && has_xyz[1] && has_xyz[2], "'", path, "' has no x, y, z fields");
  typename ::pcl::PointCloud<PointT>::Ptr cloud(new ::pcl::PointCloud<PointT>);
  ::pcl::fromPCLPointCloud2(blob, *cloud);
  cloud->sensor_origin_ = origin;
  cloud->sensor_orientation_ = orientation;
  detail::require(!cloud->empty(), "'", path, "' has no points");
  return cloud;
}

}  // namespace c2f::pcl_adapter
