#pragma once
/// @file
/// Reading point clouds through PCL (PCD: ascii, binary, binary_compressed; PLY), with clear errors: each
/// file's header is checked (c2f/io/cloud_file.hpp) before PCL's reader sees it, and the record PCL returns
/// is checked before any conversion reads it.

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
#include "c2f/io/cloud_file.hpp"
#include "c2f/pcl/cloud.hpp"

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
    if constexpr (::pcl::traits::has_xyz_v<PointT>) check_coordinates(*cloud, "'" + path + "'");
    return cloud;
  }
};

namespace io_detail {

/// What PCL's PLY reader needs beyond a well-formed header: a vertex element with float x, y, z, and list
/// properties only in faces (PCL's reader asserts on a list elsewhere).
inline void check_ply_for_pcl(const io::PlyHeader& h, const std::string& path) {
  const io::PlyElement* v = h.find("vertex");
  c2f::detail::require(v != nullptr && v->count > 0, "'", path, "' has no vertices");
  for (const auto& e : h.elements)
    for (const auto& p : e.properties)
      c2f::detail::require(!p.list || e.name == "face", "'", path, "': list property '", p.name, "' in element '",
                           e.name, "' (lists are read in faces only)");
  for (const char* axis : {"x", "y", "z"}) {
    const std::size_t i = v->find(axis);
    c2f::detail::require(i < v->properties.size(), "'", path, "' has no x, y, z fields");
    const std::string& t = v->properties[i].type;
    c2f::detail::require(t == "float" || t == "float32", "'", path, "': vertex ", axis, " is ", t,
                         " (c2f reads float coordinates)");
  }
}

/// PCL's reader on a file whose header passed the checks; an exception from inside PCL is a clear error.
template <class Reader>
int read_with_pcl(const std::string& path, CloudBlob& b, int& version) {
  try {
    Reader reader;
    return reader.read(path, b.blob, b.origin, b.orientation, version);
  } catch (const std::exception& e) {
    c2f::detail::throw_invalid("cannot read '", path, "': PCL's reader failed: ", e.what());
  }
}

/// The record PCL returned, checked before a conversion trusts it: its fields inside the point, its data
/// as long as its points need.
inline void check_blob(const ::pcl::PCLPointCloud2& b, const std::string& path) {
  const std::uint64_t n = std::uint64_t(b.width) * b.height;
  c2f::detail::require(n > 0 && !b.data.empty(), "'", path, "' has no points");
  c2f::detail::require(
      b.point_step > 0 && std::uint64_t(b.row_step) * b.height <= b.data.size() && n * b.point_step <= b.data.size(),
      "'", path, "': ", b.data.size(), " bytes of data for ", n, " points of ", b.point_step, " bytes");
  for (const auto& f : b.fields) {
    const std::uint64_t size = ::pcl::getFieldSize(f.datatype);
    c2f::detail::require(size > 0 && f.count > 0 && f.offset + size * f.count <= b.point_step, "'", path, "': field '",
                         f.name, "' lies outside its ", b.point_step, "-byte point");
  }
}

}  // namespace io_detail

/// Reads a .pcd or .ply file without converting it, so that one read can give several point types. The
/// header is checked first (io::check_pcd, io::check_ply): a file whose header claims more points than the
/// file holds, or more than `limits` allow, is refused before anything is allocated for it.
/// @throws c2f::invalid_argument when the file is missing, unreadable, of another extension, malformed,
///         truncated, empty, or has no x, y, z
inline CloudBlob load_blob(const std::string& path, const io::FileLimits& limits = {}) {
  namespace fs = std::filesystem;
  detail::require(fs::exists(path), "cannot read '", path, "': no such file");
  detail::require(fs::is_regular_file(path), "cannot read '", path, "': not a regular file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  CloudBlob b;
  b.path = path;
  int version = 0, rc = -1;
  if (ext == ".pcd") {
    const io::PcdHeader h = io::check_pcd(path, limits);
    detail::require(h.find("x") < h.fields.size() && h.find("y") < h.fields.size() && h.find("z") < h.fields.size(),
                    "'", path, "' has no x, y, z fields");
    detail::require(h.points > 0, "'", path, "' has no points");
    rc = io_detail::read_with_pcl<::pcl::PCDReader>(path, b, version);
  } else if (ext == ".ply") {
    io_detail::check_ply_for_pcl(io::check_ply(path, limits), path);
    rc = io_detail::read_with_pcl<::pcl::PLYReader>(path, b, version);
  } else {
    detail::throw_invalid("cannot read '", path, "': expected a .pcd or .ply file");
  }
  detail::require(rc >= 0, "cannot read '", path, "': not a valid ", ext.substr(1), " file (PCL error ", rc, ")");
  // Refused here, before any conversion: converting an empty blob indexes an empty vector inside PCL's
  // header (pcl::fromPCLPointCloud2), undefined behaviour that UBSan reports.
  io_detail::check_blob(b.blob, path);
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
