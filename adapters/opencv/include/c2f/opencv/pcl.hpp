#pragma once
/// @file
/// RGB-D frames as organized PCL clouds (needs both the OpenCV and the PCL adapter).

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cstdint>

#include "c2f/opencv/rgbd.hpp"

namespace c2f::opencv {

/// The organized cloud of a frame: camera frame [m], sensor at the origin, NaN where the depth is invalid
/// or outside `range`; point types with RGB get the frame's colour (grey 128 where it has none).
/// @throws c2f::invalid_argument as frame_points()
template <class PointT>
typename ::pcl::PointCloud<PointT>::Ptr frame_cloud(const RgbdFrame& frame, const DepthRange& range = {}) {
  const cv::Mat xyz = frame_points(frame, range);
  typename ::pcl::PointCloud<PointT>::Ptr cloud(new ::pcl::PointCloud<PointT>);
  cloud->width = std::uint32_t(xyz.cols);
  cloud->height = std::uint32_t(xyz.rows);
  cloud->is_dense = false;
  cloud->resize(std::size_t(xyz.cols) * std::size_t(xyz.rows));
  cloud->sensor_origin_.setZero();
  cloud->sensor_orientation_.setIdentity();
  for (int v = 0; v < xyz.rows; ++v)
    for (int u = 0; u < xyz.cols; ++u) {
      PointT& p = (*cloud)[std::size_t(v) * std::size_t(xyz.cols) + std::size_t(u)];
      const cv::Vec3f& q = xyz.at<cv::Vec3f>(v, u);
      p.x = q[0], p.y = q[1], p.z = q[2];
      if constexpr (::pcl::traits::has_color_v<PointT>) {
        if (frame.color.empty()) {
          p.r = p.g = p.b = 128;
        } else {
          const cv::Vec3b& c = frame.color.at<cv::Vec3b>(v, u);
          p.b = c[0], p.g = c[1], p.r = c[2];
        }
        p.a = 255;
      }
    }
  return cloud;
}

}  // namespace c2f::opencv
