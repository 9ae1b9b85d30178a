#pragma once
/// @file
/// Normals, keypoints and SHOT descriptors of a PCL cloud (Section 3.1: the same keypoints and
/// descriptors for training and recognition), and the c2f inputs made from them: a dense surface
/// with normals, keypoints, and one descriptor per keypoint.
///   normals:   integral images for organized clouds (PCL IntegralImageNormalEstimation), a KD
///              neighbourhood otherwise (NormalEstimationOMP); oriented towards the sensor origin
///   keypoints: uniform sampling, radius in metres or in multiples of the measured cloud resolution
///   SHOT:      pcl::SHOTEstimationOMP (352-D) or SHOTColorEstimationOMP (1344-D), computed on the whole
///              surface; descriptors with NaN (an invalid local reference frame) are dropped and counted

#include <pcl/features/integral_image_normal.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/features/shot_lrf_omp.h>
#include <pcl/features/shot_omp.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "c2f/core/detail/timer.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/sampling.hpp"
#include "c2f/core/types.hpp"
#include "c2f/pcl/cloud.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/indexed_cloud.hpp"

namespace c2f::pcl_adapter {

/// Parameters of extract_features(). A radius given as a negative number -k means k times the
/// measured cloud resolution (mean distance of a point to its nearest neighbour).
struct FeatureParams {
  float normal_radius = 0.01f;     ///< neighbourhood of normal estimation for unorganized clouds [m]
  float max_depth_change = 0.02f;  ///< integral-image normals: depth change that breaks a surface [m]
  float normal_smoothing = 10.0f;  ///< integral-image normals: smoothing window [pixels]
  bool organized_normals = true;   ///< use integral images when the cloud is organized
  float keypoint_radius = 0.01f;   ///< uniform sampling cube edge [m] (PCL's tutorial: 0.01 model, 0.03 scene)
  float shot_radius = 0.02f;       ///< SHOT support radius [m]
  bool color = false;              ///< SHOT-colour (1344-D, needs RGB) instead of SHOT (352-D)
  /// Turn each SHOT local frame so that its z axis agrees with the oriented surface normal. PCL
  /// disambiguates the sign of z by a majority of the neighbours, which on flat or nearly symmetric
  /// patches is a coin toss that differs from view to view: the descriptor then flips. Measured on
  /// rendered boxes and cans: without it a scene keypoint's SHOT is farther from the model's SHOT at the
  /// same place than from a random one (mean squared distance 1.2).
  bool orient_lrf_by_normal = true;
  float dense_radius = 0.003f;  ///< the dense surface kept for ICP and verification is sampled at this edge [m]
  int num_threads = 0;          ///< OpenMP threads of PCL's estimators (0 = all cores)
};

/// What extract_features() made.
struct CloudFeatures {
  PointNormalCloud surface;                ///< finite points with valid normals (every one, for segmentation)
  std::vector<std::size_t> surface_index;  ///< index of each surface point in the input cloud
  std::vector<std::size_t> dense;          ///< surface points kept for ICP / verification (dense_radius)
  std::vector<std::size_t> keypoints;      ///< surface points that have a descriptor
  DescriptorMatrix descriptors;            ///< one row per keypoint
  std::size_t dropped_descriptors = 0;     ///< keypoints whose descriptor had NaN (invalid LRF), dropped
  float resolution = 0.0f;                 ///< measured resolution of the input [m]
  double normals_ms = 0, keypoints_ms = 0, descriptors_ms = 0;  ///< time per step
};

/// Mean distance of a point to its nearest neighbour [m] (on at most `samples` points).
inline float cloud_resolution(const Eigen::Matrix3Xf& points, std::size_t samples = 2000) {
  if (points.cols() < 2) return 0.0f;
  const IndexedCloud<> c(points);
  const std::size_t step = std::max<std::size_t>(1, std::size_t(points.cols()) / samples);
  double sum = 0.0;
  std::size_t n = 0;
  std::size_t idx[2];
  float sq[2];
  for (Eigen::Index i = 0; i < points.cols(); i += Eigen::Index(step)) {
    if (traits::knn_search(c.index(), points.col(i).data(), 2, idx, sq) == 2) {
      sum += std::sqrt(double(sq[1]));
      ++n;
    }
  }
  return n ? float(sum / double(n)) : 0.0f;
}

namespace pcl_detail {
inline float resolve_radius(float r, float resolution, const char* what) {
  const float out = r < 0.0f ? -r * resolution : r;
  ::c2f::detail::require(out > 0.0f && std::isfinite(out), "extract_features: ", what, " must be > 0 (got ", r,
                         ", resolution ", resolution, " m)");
  return out;
}
}  // namespace pcl_detail

/// Normals, keypoints and SHOT descriptors of a cloud of PointT (x, y, z, and RGB for `color`).
/// @param keypoint_mask optional, one per input point: keypoints (and descriptors) only where it is non-zero,
///        e.g. the segment labels, so that no descriptor is computed on the table; descriptors still see
///        the whole surface
/// @throws c2f::invalid_argument when the cloud has no finite point, too few points for a descriptor,
///         or a radius is not positive
template <class PointT>
CloudFeatures extract_features(const ::pcl::PointCloud<PointT>& cloud, const FeatureParams& params = {},
                               const std::vector<std::uint32_t>* keypoint_mask = nullptr) {
  ::c2f::detail::require(!keypoint_mask || keypoint_mask->size() == cloud.size(), "extract_features: the mask has ",
                         keypoint_mask ? keypoint_mask->size() : 0, " entries for ", cloud.size(), " points");
  using Cloud = ::pcl::PointCloud<PointT>;
  CloudFeatures out;
  auto t0 = ::c2f::detail::Clock::now();
  const FinitePoints finite = finite_points(cloud, "the cloud");
  out.resolution = cloud_resolution(finite.points);

  // normals over the input (organized: integral images need the grid)
  ::pcl::PointCloud<::pcl::Normal> normals;
  if (params.organized_normals && cloud.isOrganized() && cloud.height > 1) {
    ::pcl::IntegralImageNormalEstimation<PointT, ::pcl::Normal> ne;
    ne.setNormalEstimationMethod(ne.AVERAGE_3D_GRADIENT);
    ne.setMaxDepthChangeFactor(params.max_depth_change);
    ne.setNormalSmoothingSize(params.normal_smoothing);
    ne.setInputCloud(typename Cloud::ConstPtr(&cloud, [](const Cloud*) {}));
    ne.compute(normals);
  } else {
    typename Cloud::Ptr dense(new Cloud);
    dense->reserve(finite.index.size());
    for (std::size_t i : finite.index) dense->push_back(cloud[i]);
    ::pcl::NormalEstimationOMP<PointT, ::pcl::Normal> ne(params.num_threads > 0 ? params.num_threads : 0);
    ne.setInputCloud(dense);
    ne.setRadiusSearch(pcl_detail::resolve_radius(params.normal_radius, out.resolution, "normal_radius"));
    ne.setViewPoint(cloud.sensor_origin_.x(), cloud.sensor_origin_.y(), cloud.sensor_origin_.z());
    ::pcl::PointCloud<::pcl::Normal> dn;
    ne.compute(dn);
    normals.resize(cloud.size());
    for (auto& n : normals) n.normal_x = n.normal_y = n.normal_z = std::numeric_limits<float>::quiet_NaN();
    for (std::size_t k = 0; k < finite.index.size(); ++k) normals[finite.index[k]] = dn[k];
  }
  // the surface: finite points with a valid normal, oriented towards the sensor
  const Eigen::Vector3f origin = cloud.sensor_origin_.template head<3>();
  for (std::size_t i : finite.index) {
    const Eigen::Vector3f n = normals[i].getNormalVector3fMap();
    if (n.allFinite() && n.norm() > 1e-6f) out.surface_index.push_back(i);
  }
  ::c2f::detail::require(out.surface_index.size() >= 10, "extract_features: only ", out.surface_index.size(),
                         " points have a valid normal; a descriptor needs more");
  out.surface.points.resize(3, Eigen::Index(out.surface_index.size()));
  out.surface.normals.resize(3, Eigen::Index(out.surface_index.size()));
  for (std::size_t k = 0; k < out.surface_index.size(); ++k) {
    const std::size_t i = out.surface_index[k];
    const Eigen::Vector3f p = cloud[i].getVector3fMap();
    Eigen::Vector3f n = normals[i].getNormalVector3fMap().normalized();
    if (n.dot(origin - p) < 0.0f) n = -n;
    out.surface.points.col(Eigen::Index(k)) = p;
    out.surface.normals.col(Eigen::Index(k)) = n;
    normals[i].normal_x = n.x();
    normals[i].normal_y = n.y();
    normals[i].normal_z = n.z();
  }
  out.normals_ms = ::c2f::detail::ms_since(t0);

  t0 = ::c2f::detail::Clock::now();
  const float kr = pcl_detail::resolve_radius(params.keypoint_radius, out.resolution, "keypoint_radius");
  const float sr = pcl_detail::resolve_radius(params.shot_radius, out.resolution, "shot_radius");
  const float dr = pcl_detail::resolve_radius(params.dense_radius, out.resolution, "dense_radius");
  out.dense = uniform_sample(out.surface.points, dr);
  std::vector<std::size_t> candidates = uniform_sample(out.surface.points, kr);
  if (keypoint_mask) {
    std::vector<std::size_t> masked;
    for (std::size_t k : candidates)
      if ((*keypoint_mask)[out.surface_index[k]] != 0) masked.push_back(k);
    candidates.swap(masked);
  }
  out.keypoints_ms = ::c2f::detail::ms_since(t0);

  t0 = ::c2f::detail::Clock::now();
  typename Cloud::Ptr surface(new Cloud);
  ::pcl::PointCloud<::pcl::Normal>::Ptr surface_normals(new ::pcl::PointCloud<::pcl::Normal>);
  surface->reserve(out.surface_index.size());
  for (std::size_t i : out.surface_index) {
    surface->push_back(cloud[i]);
    surface_normals->push_back(normals[i]);
  }
  typename Cloud::Ptr keys(new Cloud);
  for (std::size_t k : candidates) keys->push_back((*surface)[k]);
  auto tree = std::make_shared<::pcl::search::KdTree<PointT>>();
  ::pcl::PointCloud<::pcl::ReferenceFrame>::Ptr frames;
  if (params.orient_lrf_by_normal) {
    frames.reset(new ::pcl::PointCloud<::pcl::ReferenceFrame>);
    ::pcl::SHOTLocalReferenceFrameEstimationOMP<PointT, ::pcl::ReferenceFrame> lrf;
    lrf.setNumberOfThreads(unsigned(std::max(0, params.num_threads)));
    lrf.setRadiusSearch(sr);
    lrf.setSearchMethod(tree);
    lrf.setInputCloud(keys);
    lrf.setSearchSurface(surface);
    lrf.compute(*frames);
    for (std::size_t k = 0; k < frames->size() && k < candidates.size(); ++k) {
      float* y = (*frames)[k].y_axis;
      float* z = (*frames)[k].z_axis;
      const auto& n = (*surface_normals)[candidates[k]];
      if (z[0] * n.normal_x + z[1] * n.normal_y + z[2] * n.normal_z < 0.0f)
        for (int c = 0; c < 3; ++c) {  // a half turn about x: z and y flip, the frame stays right-handed
          z[c] = -z[c];
          y[c] = -y[c];
        }
    }
  }
  std::vector<const float*> rows;
  std::size_t dim = 0;
  ::pcl::PointCloud<::pcl::SHOT352> shot;
  ::pcl::PointCloud<::pcl::SHOT1344> shot_color;
  auto compute = [&](auto& est, auto& result) {  // SHOT and SHOT-colour take the same inputs
    est.setRadiusSearch(sr);
    est.setSearchMethod(tree);
    est.setInputCloud(keys);
    est.setInputNormals(surface_normals);
    est.setSearchSurface(surface);
    if (frames) est.setInputReferenceFrames(frames);
    est.compute(result);
    for (const auto& d : result) rows.push_back(d.descriptor);
  };
  if (params.color) {
    if constexpr (::pcl::traits::has_color_v<PointT>) {
      ::pcl::SHOTColorEstimationOMP<PointT, ::pcl::Normal, ::pcl::SHOT1344> est(params.num_threads);
      compute(est, shot_color);
      dim = 1344;
    } else {
      ::c2f::detail::throw_invalid("extract_features: SHOT-colour needs a point type with RGB");
    }
  } else {
    ::pcl::SHOTEstimationOMP<PointT, ::pcl::Normal, ::pcl::SHOT352> est(params.num_threads);
    compute(est, shot);
    dim = 352;
  }
  std::vector<std::size_t> kept;
  for (std::size_t k = 0; k < rows.size() && k < candidates.size(); ++k) {
    bool ok = true;
    float sum = 0.0f;
    for (std::size_t j = 0; j < dim && ok; ++j) {
      ok = std::isfinite(rows[k][j]);
      sum += std::abs(rows[k][j]);
    }
    if (ok && sum > 0.0f) kept.push_back(k);  // an all-zero descriptor (no neighbours) says nothing either
  }
  out.dropped_descriptors = candidates.size() - kept.size();
  out.descriptors.resize(Eigen::Index(kept.size()), Eigen::Index(dim));
  for (std::size_t r = 0; r < kept.size(); ++r) {
    std::copy(rows[kept[r]], rows[kept[r]] + dim, out.descriptors.row(Eigen::Index(r)).data());
    out.keypoints.push_back(candidates[kept[r]]);
  }
  out.descriptors_ms = ::c2f::detail::ms_since(t0);
  ::c2f::detail::require(!out.keypoints.empty() || keypoint_mask,
                         "extract_features: no keypoint got a valid descriptor (", candidates.size(),
                         " keypoints, SHOT radius ", sr, " m): the cloud has too few points");
  return out;
}

/// The dense model (ICP, verification) of extracted features: the dense points with their normals.
inline PointNormalCloud dense_surface(const CloudFeatures& f) { return select_points(f.surface, f.dense); }

/// Keypoints (positions and normals) of extracted features, for FeatureDatabaseBuilder::add_surface.
inline PointNormalCloud keypoint_cloud(const CloudFeatures& f) { return select_points(f.surface, f.keypoints); }

}  // namespace c2f::pcl_adapter
