#pragma once
/// @file
/// Rendered views of a complete model (c2f/pipeline/model_views.hpp) as organized PCL clouds, so that a
/// point model or a mesh is trained exactly as recorded views are: the same normals, keypoints and SHOT.

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "c2f/pipeline/model_views.hpp"

namespace c2f::pcl_adapter {

/// An organized cloud of a rendered view, camera frame, sensor at the origin; NaN where the view sees
/// nothing. Point types with RGB get the view's colours, or `grey` where it has none. With `margin` >= 0
/// the cloud is cropped to the pixels that see the model plus that many pixels on each side (as recorded
/// views of an object alone are); -1 keeps the whole image.
template <class PointT>
typename ::pcl::PointCloud<PointT>::Ptr view_cloud(const ModelView& view, int margin = 4, std::uint8_t grey = 128) {
  typename ::pcl::PointCloud<PointT>::Ptr cloud(new ::pcl::PointCloud<PointT>);
  const int W = view.camera.width, H = view.camera.height;
  int u0 = 0, v0 = 0, u1 = W - 1, v1 = H - 1;
  if (margin >= 0) {
    u0 = W, v0 = H, u1 = -1, v1 = -1;
    for (int v = 0; v < H; ++v)
      for (int u = 0; u < W; ++u)
        if (std::isfinite(view.depth[std::size_t(v) * std::size_t(W) + std::size_t(u)]))
          u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
    if (u1 < 0) u0 = v0 = 0, u1 = v1 = std::min(2, std::min(W, H) - 1);  // nothing seen: a tiny empty image
    u0 = std::max(0, u0 - margin), v0 = std::max(0, v0 - margin);
    u1 = std::min(W - 1, u1 + margin), v1 = std::min(H - 1, v1 + margin);
  }
  const int w = u1 - u0 + 1, h = v1 - v0 + 1;
  cloud->width = std::uint32_t(w);
  cloud->height = std::uint32_t(h);
  cloud->is_dense = false;
  cloud->resize(std::size_t(w) * std::size_t(h));
  cloud->sensor_origin_.setZero();
  cloud->sensor_orientation_.setIdentity();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int u = x + u0, v = y + v0;
      const std::size_t k = std::size_t(v) * std::size_t(W) + std::size_t(u);
      PointT& p = (*cloud)[std::size_t(y) * std::size_t(w) + std::size_t(x)];
      if (std::isfinite(view.depth[k]))
        p.getVector3fMap() = view.point(u, v);
      else
        p.x = p.y = p.z = nan;
      if constexpr (::pcl::traits::has_color_v<PointT>) {
        if (view.colours.empty()) {
          p.r = p.g = p.b = grey;
        } else {
          const Eigen::Vector3f c = 255.0f * view.colours[k];
          p.r = std::uint8_t(std::lround(c.x())), p.g = std::uint8_t(std::lround(c.y())),
          p.b = std::uint8_t(std::lround(c.z()));
        }
        p.a = 255;
      }
    }
  return cloud;
}

}  // namespace c2f::pcl_adapter
