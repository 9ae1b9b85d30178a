#pragma once
/// @file
/// Reading point clouds through PCL (PCD: ascii, binary, binary_compressed; PLY), with clear errors.

#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>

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
  typename ::pcl::PointCloud<PointT>::Ptr cloud(new ::pcl::PointCloud<PointT>);
  int rc = -1;
  if (ext == ".pcd") {
    ::pcl::PCDReader reader;
    rc = reader.read(path, *cloud);
  } else if (ext == ".ply") {
    ::pcl::PLYReader reader;
    rc = reader.read(path, *cloud);
  } else {
    detail::throw_invalid("cannot read '", path, "': expected a .pcd or .ply file");
  }
  detail::require(rc >= 0, "cannot read '", path, "': not a valid ", ext.substr(1), " file (PCL error ", rc, ")");
  detail::require(!cloud->empty(), "'", path, "' has no points");
  return cloud;
}

}  // namespace c2f::pcl_adapter
