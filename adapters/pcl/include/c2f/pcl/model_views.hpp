#pragma once
/// @file
/// Rendered views of a complete model (c2f/pipeline/model_views.hpp) as organized PCL clouds, so that a
/// point model or a mesh is trained exactly as recorded views are: the same normals, keypoints and SHOT; and a
/// model file as the views to train (ModelFileViews).

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <utility>

#include "c2f/pcl/cloud.hpp"
#include "c2f/pcl/io.hpp"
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

/// A model file as the views to train: in metres (its units given, or model_units()), and either as it is (one
/// recorded view: an organized cloud, or one that faces too few directions to be complete) or, when it is a
/// complete 3D model (surface_coverage() >= `min_coverage`), as views rendered from a sphere of viewpoints, made
/// one at a time. The file's normals, where it has them, orient the discs; its colours colour the views.
template <class PointT>
class ModelFileViews {
 public:
  using CloudPtr = typename ::pcl::PointCloud<PointT>::Ptr;
  /// @param file  a .pcd or .ply model
  /// @param scale metres per unit of the file, or 0: model_units()
  /// @param views -1: render when complete, with `params.num_views`; 0: never render; N > 0: render every
  ///        unorganized file from N viewpoints
  /// @throws c2f::invalid_argument on an unreadable file, no finite point, or bad parameters
  ModelFileViews(const std::string& file, double scale = 0.0, int views = -1, const ModelViewParams& params = {},
                 double min_coverage = 0.9) {
    ::c2f::detail::require(scale >= 0.0 && std::isfinite(scale), "ModelFileViews: the scale must be >= 0");
    const CloudBlob blob = load_blob(file);
    cloud_ = blob.template to_cloud<PointT>();
    const FinitePoints finite = finite_points(*cloud_, ("model '" + file + "'").c_str());
    scale_ = scale > 0.0 ? scale : model_units(finite.points);
    if (scale_ != 1.0) {
      for (auto& p : *cloud_) p.getVector3fMap() *= float(scale_);
      cloud_->sensor_origin_.template head<3>() *= float(scale_);
    }
    const Eigen::Matrix3Xf pts = finite.points * float(scale_);
    diameter_ = approximate_diameter(pts);
    if ((cloud_->isOrganized() && cloud_->height > 1) || views == 0 || pts.cols() < 13) return;
    coverage_ = surface_coverage(pts, params.num_threads);
    if (views < 0 && coverage_ < min_coverage) return;
    ModelViewParams vp = params;
    if (views > 0) vp.num_views = std::size_t(views);
    Eigen::Matrix3Xf normals, colours;
    if (blob.has_field("normal_x")) {
      const auto n = blob.template to_cloud<::pcl::Normal>();
      normals.resize(3, Eigen::Index(finite.index.size()));
      for (std::size_t k = 0; k < finite.index.size(); ++k)
        normals.col(Eigen::Index(k)) = (*n)[finite.index[k]].getNormalVector3fMap();
      if (!normals.allFinite() || (normals.colwise().norm().array() < 1e-6f).any()) normals.resize(3, 0);
    }
    if constexpr (::pcl::traits::has_color_v<PointT>) {
      if (blob.has_field("rgb") || blob.has_field("rgba") || blob.has_field("red")) {
        colours.resize(3, Eigen::Index(finite.index.size()));
        for (std::size_t k = 0; k < finite.index.size(); ++k) {
          const PointT& p = (*cloud_)[finite.index[k]];
          colours.col(Eigen::Index(k)) = Eigen::Vector3f(p.r, p.g, p.b) / 255.0f;
        }
      }
    }
    renderer_ = std::make_shared<const ModelViewRenderer>(pts, normals, vp, colours);
  }
  bool rendered() const { return bool(renderer_); }
  std::size_t size() const { return renderer_ ? renderer_->size() : 1; }
  double scale() const { return scale_; }        ///< metres per unit of the file
  double coverage() const { return coverage_; }  ///< surface_coverage(), -1 where not measured (organized, views = 0)
  double diameter() const { return diameter_; }  ///< [m]
  const ModelViewRenderer* renderer() const { return renderer_.get(); }
  /// View i [m] and its pose T_view_model (the file itself, identity, when not rendered). Thread-safe.
  std::pair<CloudPtr, Eigen::Matrix4f> view(std::size_t i) const {
    if (!renderer_) return {cloud_, Eigen::Matrix4f::Identity()};
    return {view_cloud<PointT>(renderer_->render(i)), renderer_->pose(i)};
  }

 private:
  CloudPtr cloud_;
  std::shared_ptr<const ModelViewRenderer> renderer_;
  double scale_ = 1.0, coverage_ = -1.0, diameter_ = 0.0;
};

}  // namespace c2f::pcl_adapter
