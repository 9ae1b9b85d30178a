#pragma once
/// @file
/// Normals, keypoints and SHOT descriptors of a PCL cloud (Section 3.1: the same keypoints and
/// descriptors for training and recognition), and the c2f inputs made from them: a dense surface
/// with normals, keypoints, and one descriptor per keypoint.
///   normals:   integral images for organized clouds (PCL's AVERAGE_3D_GRADIENT method, rows in parallel), a KD
///              neighbourhood otherwise (NormalEstimationOMP); oriented towards the sensor origin
///   keypoints: uniform sampling, radius in metres or in multiples of the measured cloud resolution
///   SHOT:      pcl::SHOTEstimationOMP (352-D) or SHOTColorEstimationOMP (1344-D), computed on the whole
///              surface, each keypoint's neighbourhood searched once on a voxel grid (GridRadiusSearch);
///              descriptors with NaN (an invalid local reference frame) are dropped and counted
///   your own:  any type of the descriptor concept (see extract_features with a descriptor; ShotDescriptor is one)
///              in SHOT's place, with the same normals, keypoints and supports

#include <pcl/features/normal_3d_omp.h>
#include <pcl/features/shot_lrf_omp.h>
#include <pcl/features/shot_omp.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/detail/timer.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/sampling.hpp"
#include "c2f/core/types.hpp"
#include "c2f/pcl/cloud.hpp"
#include "c2f/pcl/grid_search.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/indexed_cloud.hpp"

namespace c2f::pcl_adapter {

namespace pcl_detail {
/// Integral images (w+1) x (h+1) of an organized cloud's central differences along x and y (zero on the image
/// border, as PCL leaves them) and of their finite count, in double as PCL's.
struct GradientIntegrals {
  std::size_t W = 0;  ///< w + 1
  std::vector<Eigen::Vector3d> ix, iy;
  std::vector<std::uint32_t> cx, cy;
};

template <class PointT>
GradientIntegrals gradient_integrals(const ::pcl::PointCloud<PointT>& cloud, std::size_t threads) {
  const std::size_t w = cloud.width, h = cloud.height, n = w * h;
  // central differences (zero on the image border, as PCL leaves them)
  std::vector<Eigen::Vector3f> dx(n, Eigen::Vector3f::Zero()), dy(n, Eigen::Vector3f::Zero());
  ::c2f::detail::parallel_for(h - 2, threads, [&](std::size_t t) {
    const std::size_t r = t + 1;
    for (std::size_t c = 1; c + 1 < w; ++c) {
      dx[r * w + c] = cloud[r * w + c + 1].getVector3fMap() - cloud[r * w + c - 1].getVector3fMap();
      dy[r * w + c] = cloud[(r + 1) * w + c].getVector3fMap() - cloud[(r - 1) * w + c].getVector3fMap();
    }
  });
  // integral images (w+1) x (h+1) of the finite differences and of their count, in double as PCL's
  GradientIntegrals g;
  const std::size_t W = g.W = w + 1;
  g.ix.assign(W * (h + 1), Eigen::Vector3d::Zero());
  g.iy.assign(g.ix.size(), Eigen::Vector3d::Zero());
  g.cx.assign(g.ix.size(), 0);
  g.cy.assign(g.ix.size(), 0);
  auto &ix = g.ix, &iy = g.iy;
  auto &cx = g.cx, &cy = g.cy;
  ::c2f::detail::parallel_for(h, threads, [&](std::size_t r) {  // prefix sums along each row
    Eigen::Vector3d sx = Eigen::Vector3d::Zero(), sy = Eigen::Vector3d::Zero();
    std::uint32_t nx = 0, ny = 0;
    for (std::size_t c = 0; c < w; ++c) {
      const Eigen::Vector3f& a = dx[r * w + c];
      const Eigen::Vector3f& b = dy[r * w + c];
      if (std::isfinite(a.sum())) sx += a.cast<double>(), ++nx;
      if (std::isfinite(b.sum())) sy += b.cast<double>(), ++ny;
      const std::size_t o = (r + 1) * W + c + 1;
      ix[o] = sx, iy[o] = sy, cx[o] = nx, cy[o] = ny;
    }
  });
  const std::size_t col_blocks = (W + 63) / 64;
  ::c2f::detail::parallel_for(col_blocks, threads, [&](std::size_t b) {  // ... then down each column
    const std::size_t c1 = std::min(W, (b + 1) * 64);
    for (std::size_t r = 2; r <= h; ++r)
      for (std::size_t c = b * 64; c < c1; ++c) {
        ix[r * W + c] += ix[(r - 1) * W + c], iy[r * W + c] += iy[(r - 1) * W + c];
        cx[r * W + c] += cx[(r - 1) * W + c], cy[r * W + c] += cy[(r - 1) * W + c];
      }
  });
  return g;
}

/// PCL's depth-change map of an organized cloud (a step over 2 max_depth_change (z + 1), or a missing depth) and
/// the chamfer distance (1 and 1.4) of every pixel to the nearest change [pixels].
template <class PointT>
std::vector<float> depth_change_distance(const ::pcl::PointCloud<PointT>& cloud, float max_depth_change) {
  const std::size_t w = cloud.width, h = cloud.height, n = w * h;
  std::vector<float> dist(n, float(w + h));
  for (std::size_t r = 0; r + 1 < h; ++r)
    for (std::size_t c = 0; c + 1 < w; ++c) {
      const std::size_t i = r * w + c;
      const float z = cloud[i].z, zr = cloud[i + 1].z, zd = cloud[i + w].z;
      const float limit = max_depth_change * (std::abs(z) + 1.0f) * 2.0f;
      if (std::fabs(z - zr) > limit || !std::isfinite(z) || !std::isfinite(zr)) dist[i] = dist[i + 1] = 0.0f;
      if (std::fabs(z - zd) > limit || !std::isfinite(z) || !std::isfinite(zd)) dist[i] = dist[i + w] = 0.0f;
    }
  for (std::size_t r = 1; r < h; ++r)
    for (std::size_t c = 1; c < w; ++c) {
      float& d = dist[r * w + c];
      const float* up = &dist[(r - 1) * w];
      // PCL reads one past the row's end here (the next row's first pixel); so do we, for the same result
      const float m =
          std::min(std::min(up[c - 1] + 1.4f, up[c] + 1.0f), std::min(dist[r * w + c - 1] + 1.0f, up[c + 1] + 1.4f));
      if (m < d) d = m;
    }
  for (std::size_t r = h - 1; r-- > 0;)
    for (std::size_t c = w - 1; c-- > 0;) {
      float& d = dist[r * w + c];
      const float* down = &dist[(r + 1) * w];
      // at c == 0 the lower-left neighbour is the last pixel of row r (PCL's read), still inside the image
      const float m = std::min(std::min(dist[(r + 1) * w + c - 1] + 1.4f, down[c] + 1.0f),
                               std::min(dist[r * w + c + 1] + 1.0f, down[c + 1] + 1.4f));
      if (m < d) d = m;
    }
  return dist;
}
}  // namespace pcl_detail

/// Normals of an organized cloud by integral images of 3D gradients: PCL's
/// IntegralImageNormalEstimation with AVERAGE_3D_GRADIENT, a depth-change map (factor
/// `max_depth_change`), the chamfer distance to the nearest depth change, and a window of
/// min(distance, smoothing) pixels, the border of `smoothing` pixels left NaN (PCL's
/// BORDER_POLICY_IGNORE) -- the same arithmetic, so the same normals up to rounding, but with the
/// rows in parallel and without PCL's per-call allocations. Normals are not oriented (the caller
/// turns them towards the sensor); NaN where there is none. One per pixel, row-major.
/// @throws c2f::invalid_argument when the cloud is not organized or smoothing is not positive
template <class PointT>
std::vector<Eigen::Vector3f> integral_image_normals(const ::pcl::PointCloud<PointT>& cloud, float max_depth_change,
                                                    float smoothing, int num_threads = 0) {
  ::c2f::detail::require(cloud.isOrganized() && cloud.height > 2 && cloud.width > 2,
                         "integral_image_normals: the cloud must be organized (width x height, both > 2)");
  ::c2f::detail::require(smoothing > 0.0f && std::isfinite(smoothing),
                         "integral_image_normals: smoothing must be > 0 pixels, got ", smoothing);
  const std::size_t w = cloud.width, h = cloud.height, n = w * h;
  const std::size_t threads = num_threads > 0 ? std::size_t(num_threads) : 0;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<Eigen::Vector3f> out(n, Eigen::Vector3f::Constant(nan));
  const pcl_detail::GradientIntegrals g = pcl_detail::gradient_integrals(cloud, threads);
  const std::vector<float> dist = pcl_detail::depth_change_distance(cloud, max_depth_change);
  const std::size_t W = g.W;
  const auto &ix = g.ix, &iy = g.iy;
  const auto &cx = g.cx, &cy = g.cy;
  // normals: the window's summed gradients, n = sum(dy) x sum(dx)
  const std::size_t border = std::size_t(int(smoothing));
  if (h <= 2 * border || w <= 2 * border) return out;
  ::c2f::detail::parallel_for(h - 2 * border, threads, [&](std::size_t t) {
    const std::size_t r = t + border;
    for (std::size_t c = border; c < w - border; ++c) {
      const std::size_t i = r * w + c;
      if (!std::isfinite(cloud[i].z)) continue;
      const float s = std::min(dist[i], smoothing);
      if (!(s > 2.0f)) continue;
      const std::size_t size = std::size_t(int(s)), half = size / 2;
      const std::size_t x0 = c - half, y0 = r - half;
      const std::size_t ul = y0 * W + x0, ur = ul + size, ll = (y0 + size) * W + x0, lr = ll + size;
      if (cx[lr] + cx[ul] - cx[ur] - cx[ll] == 0 || cy[lr] + cy[ul] - cy[ur] - cy[ll] == 0) continue;
      const Eigen::Vector3d gx = ix[lr] + ix[ul] - ix[ur] - ix[ll];
      const Eigen::Vector3d gy = iy[lr] + iy[ul] - iy[ur] - iy[ll];
      Eigen::Vector3d nv = gy.cross(gx);
      const double len = nv.squaredNorm();
      if (len == 0.0) continue;
      nv /= std::sqrt(len);
      out[i] = nv.cast<float>();
    }
  });
  return out;
}

/// Normals where integral_image_normals() leaves none although the point is finite: within two pixels of a
/// depth change or a hole, and in the image's border of `smoothing` pixels. The plane through the finite
/// points of the (2 radius_px + 1)^2 window that lie within max_distance of the centre (the side of the depth
/// change the point is on), when at least 5 do (the centre among them) and they span a plane (the middle
/// eigenvalue of their covariance above 1e-6 of the largest: points on a line give none). Normals already
/// finite are left as they are; the new ones are unit length, not oriented. Integral images leave a band of
/// some three pixels around every silhouette, rim and hole without normals: on a small object a large share
/// of its pixels, among them a print around its rim (docs/concepts.md has the figures). max_distance does not
/// grow with the depth: where the pixels are more than max_distance / 2 apart (about 5 m for 1 cm at fx = 525)
/// too few points qualify and the point stays without a normal.
/// @return the number of normals filled
/// @throws c2f::invalid_argument when the cloud is not organized, sizes differ, radius_px is not in
///         [1, 1000] or max_distance is not > 0
template <class PointT>
std::size_t fill_edge_normals(const ::pcl::PointCloud<PointT>& cloud, std::vector<Eigen::Vector3f>& normals,
                              int radius_px, float max_distance, int num_threads = 0) {
  ::c2f::detail::require(cloud.isOrganized() && normals.size() == cloud.size(),
                         "fill_edge_normals: an organized cloud and one normal per point are needed");
  ::c2f::detail::require(radius_px > 0 && radius_px <= 1000 && max_distance > 0.0f,
                         "fill_edge_normals: radius_px must be in [1, 1000] and max_distance > 0");
  const int w = int(cloud.width), h = int(cloud.height);
  const double max_sq = double(max_distance) * double(max_distance);
  std::vector<std::size_t> filled(std::size_t(h), 0);
  ::c2f::detail::parallel_for(std::size_t(h), num_threads > 0 ? std::size_t(num_threads) : 0, [&](std::size_t r) {
    const int v = int(r);
    for (int u = 0; u < w; ++u) {
      const std::size_t i = std::size_t(v) * std::size_t(w) + std::size_t(u);
      const Eigen::Vector3f c = cloud[i].getVector3fMap();
      if (normals[i].allFinite() || !c.allFinite()) continue;
      // sums of the centred offsets and their products (as the covariance of the window, better conditioned)
      double s[3] = {0, 0, 0}, ss[6] = {0, 0, 0, 0, 0, 0};
      int n = 0;
      for (int y = std::max(0, v - radius_px); y <= std::min(h - 1, v + radius_px); ++y)
        for (int x = std::max(0, u - radius_px); x <= std::min(w - 1, u + radius_px); ++x) {
          const Eigen::Vector3f q = cloud[std::size_t(y) * std::size_t(w) + std::size_t(x)].getVector3fMap();
          if (!q.allFinite()) continue;
          const double dx = double(q.x()) - c.x(), dy = double(q.y()) - c.y(), dz = double(q.z()) - c.z();
          if (dx * dx + dy * dy + dz * dz > max_sq) continue;
          s[0] += dx, s[1] += dy, s[2] += dz;
          ss[0] += dx * dx, ss[1] += dx * dy, ss[2] += dx * dz, ss[3] += dy * dy, ss[4] += dy * dz, ss[5] += dz * dz;
          ++n;
        }
      if (n < 5) continue;
      const Eigen::Vector3d m = Eigen::Vector3d(s[0], s[1], s[2]) / n;
      Eigen::Matrix3d cov;
      cov << ss[0], ss[1], ss[2], ss[1], ss[3], ss[4], ss[2], ss[4], ss[5];
      cov = cov / n - m * m.transpose();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
      if (es.info() != Eigen::Success || !(es.eigenvalues()(1) > 1e-6 * es.eigenvalues()(2)))
        continue;  // a line or a point (up to rounding): no plane
      const Eigen::Vector3d nv = es.eigenvectors().col(0);
      if (!nv.allFinite()) continue;
      normals[i] = nv.cast<float>();
      ++filled[r];
    }
  });
  std::size_t total = 0;
  for (std::size_t f : filled) total += f;
  return total;
}

/// Parameters of extract_features(). A radius in metres given as a negative number -k means k times the
/// measured cloud resolution (mean distance of a point to its nearest neighbour); the edge-normal
/// parameters take no such form.
struct FeatureParams {
  float normal_radius = 0.01f;  ///< neighbourhood of normal estimation for unorganized clouds [m]
  /// integral-image normals: a depth step breaks the surface where it exceeds 2 max_depth_change (z + 1)
  /// (z in m; PCL's depth-change factor)
  float max_depth_change = 0.02f;
  float normal_smoothing = 10.0f;  ///< integral-image normals: smoothing window [pixels]
  bool organized_normals = true;   ///< use integral images when the cloud is organized
  /// With integral images: where they leave a finite point without a normal (near depth changes and holes),
  /// the plane of the finite points within edge_normal_distance in a (2 edge_normal_radius_px + 1)^2 window
  /// gives it one (fill_edge_normals); 0 = off, those points are left out of the surface. In [0, 1000].
  int edge_normal_radius_px = 3;
  float edge_normal_distance = 0.01f;  ///< [m], > 0
  float keypoint_radius = 0.01f;       ///< uniform sampling cube edge [m] (PCL's tutorial: 0.01 model, 0.03 scene)
  /// SHOT support radius [m]. This and the next two are SHOT's (ShotDescriptor::from): extract_features with a
  /// descriptor of its own does not read them.
  float shot_radius = 0.02f;
  bool color = false;  ///< SHOT-colour (1344-D, needs RGB) instead of SHOT (352-D)
  /// Turn each SHOT local frame so that its z axis agrees with the oriented surface normal. PCL
  /// disambiguates the sign of z by a majority of the neighbours, which on flat or nearly symmetric
  /// patches is a coin toss that differs from view to view: the descriptor then flips, and the SHOT of a keypoint
  /// on a box face in one view can be as far from the SHOT at the same place in another view as from a random one
  /// (docs/concepts.md has the figures).
  bool orient_lrf_by_normal = true;
  /// Search each keypoint's support once on a voxel grid (GridRadiusSearch) and give the same neighbours to
  /// every estimator that asks (SHOT: the local frame, with orient_lrf_by_normal, and the histogram); false:
  /// PCL's KD tree, which SHOT's two estimators query three times per keypoint. The neighbours and their order
  /// are the same either way.
  bool grid_search = true;
  float dense_radius = 0.003f;  ///< the dense surface kept for ICP and verification is sampled at this edge [m]
  /// With a keypoint mask: the descriptors see the masked points only (their support and local frames),
  /// e.g. the segments without the table. Models trained on views of the object alone have no table in
  /// their supports; a scene's table would fill the support of every keypoint near an object's base, and
  /// of every keypoint of a flat object (scissors 2 cm tall), so that its descriptors match nothing.
  bool mask_support = false;
  int num_threads = 0;  ///< threads of the normals and of PCL's (OpenMP) estimators (0 = all cores)
  /// The most the descriptors of one cloud may take [bytes]: a keypoint radius far below the cloud's spacing
  /// makes every point a keypoint, and 300k SHOT-colour descriptors take 1.6 GB. Refused before any is computed.
  std::uint64_t max_descriptor_bytes = std::uint64_t{256} << 20;
};

/// What extract_features() made.
struct CloudFeatures {
  PointNormalCloud surface;                ///< finite points with valid normals (every one, for segmentation)
  std::vector<std::size_t> surface_index;  ///< index of each surface point in the input cloud
  Eigen::Matrix3Xf colours;                ///< RGB in [0, 1] of each surface point (point types with RGB), or empty
  std::vector<std::size_t> dense;          ///< surface points kept for ICP / verification (dense_radius)
  std::vector<std::size_t> keypoints;      ///< surface points that have a descriptor
  DescriptorMatrix descriptors;            ///< one row per keypoint
  std::size_t dropped_descriptors = 0;     ///< keypoints whose descriptor had NaN (invalid LRF), dropped
  float resolution = 0.0f;  ///< measured resolution of the input [m]; measured only when a radius is negative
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

/// Indices of the points that lie within `radius` of one of points[centres] (and some a little farther:
/// every point of a grid cell of edge `radius` next to a centre's cell), in ascending order.
inline std::vector<std::size_t> points_near(const Eigen::Matrix3Xf& points, const std::vector<std::size_t>& centres,
                                            float radius) {
  std::vector<std::size_t> out;
  if (centres.empty()) return out;
  Eigen::Vector3f lo = points.col(Eigen::Index(centres.front())), hi = lo;
  for (std::size_t c : centres) {
    lo = lo.cwiseMin(points.col(Eigen::Index(c)));
    hi = hi.cwiseMax(points.col(Eigen::Index(c)));
  }
  lo.array() -= radius;  // one cell of margin on every side
  const Eigen::Array3f extent = ((hi - lo).array() / radius).floor() + 2.0f;
  if (!extent.allFinite() || double(extent.x()) * extent.y() * extent.z() > 6.4e7) {  // a grid too large: all
    out.resize(std::size_t(points.cols()));
    for (std::size_t i = 0; i < out.size(); ++i) out[i] = i;
    return out;
  }
  const Eigen::Array3i dims = extent.cast<int>().cwiseMax(1);
  std::vector<std::uint8_t> cell(std::size_t(dims.prod()), 0);
  for (std::size_t c : centres) {
    const Eigen::Array3i g = ((points.col(Eigen::Index(c)) - lo).array() / radius).floor().cast<int>();
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const Eigen::Array3i q = g + Eigen::Array3i(dx, dy, dz);
          if ((q >= 0).all() && (q < dims).all()) cell[std::size_t((q.z() * dims.y() + q.y()) * dims.x() + q.x())] = 1;
        }
  }
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Array3f g = (points.col(i) - lo).array() / radius;
    if ((g < 0.0f).any() || (g >= dims.cast<float>()).any()) continue;
    const Eigen::Array3i q = g.floor().cast<int>();
    if (cell[std::size_t((q.z() * dims.y() + q.y()) * dims.x() + q.x())]) out.push_back(std::size_t(i));
  }
  return out;
}
}  // namespace pcl_detail

namespace pcl_detail {

/// Step 1: a normal per input point (NaN where there is none): integral images on an organized cloud (with the
/// edge normals filled), else a KD neighbourhood over the finite points, turned towards the sensor.
template <class PointT>
::pcl::PointCloud<::pcl::Normal> cloud_normals(const ::pcl::PointCloud<PointT>& cloud, const FinitePoints& finite,
                                               const FeatureParams& params, float resolution) {
  using Cloud = ::pcl::PointCloud<PointT>;
  ::pcl::PointCloud<::pcl::Normal> normals;
  if (params.organized_normals && cloud.isOrganized() && cloud.height > 1) {
    std::vector<Eigen::Vector3f> nv =
        integral_image_normals(cloud, params.max_depth_change, params.normal_smoothing, params.num_threads);
    if (params.edge_normal_radius_px > 0)
      fill_edge_normals(cloud, nv, params.edge_normal_radius_px, params.edge_normal_distance, params.num_threads);
    normals.resize(cloud.size());
    for (std::size_t i = 0; i < nv.size(); ++i) normals[i].getNormalVector3fMap() = nv[i];
    return normals;
  }
  typename Cloud::Ptr dense(new Cloud);
  dense->reserve(finite.index.size());
  for (std::size_t i : finite.index) dense->push_back(cloud[i]);
  ::pcl::NormalEstimationOMP<PointT, ::pcl::Normal> ne(params.num_threads > 0 ? params.num_threads : 0);
  ne.setInputCloud(dense);
  ne.setRadiusSearch(resolve_radius(params.normal_radius, resolution, "normal_radius"));
  ne.setViewPoint(cloud.sensor_origin_.x(), cloud.sensor_origin_.y(), cloud.sensor_origin_.z());
  ::pcl::PointCloud<::pcl::Normal> dn;
  ne.compute(dn);
  normals.resize(cloud.size());
  for (auto& n : normals) n.normal_x = n.normal_y = n.normal_z = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t k = 0; k < finite.index.size(); ++k) normals[finite.index[k]] = dn[k];
  return normals;
}

/// Step 1's surface: the finite points with a valid normal (out.surface_index, out.surface), the normals made unit
/// length and turned towards the sensor (in `normals` too, for SHOT), and their colours (point types with RGB).
template <class PointT>
void oriented_surface(const ::pcl::PointCloud<PointT>& cloud, const FinitePoints& finite,
                      ::pcl::PointCloud<::pcl::Normal>& normals, CloudFeatures& out) {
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
  if constexpr (::pcl::traits::has_color_v<PointT>) {
    out.colours.resize(3, Eigen::Index(out.surface_index.size()));
    for (std::size_t k = 0; k < out.surface_index.size(); ++k) {
      const PointT& q = cloud[out.surface_index[k]];
      out.colours.col(Eigen::Index(k)) = Eigen::Vector3f(float(q.r), float(q.g), float(q.b)) / 255.0f;
    }
  }
}

/// Step 2: the dense points (out.dense, a cube edge of `dense_radius`) and the keypoint candidates (returned,
/// `keypoint_radius`) by uniform sampling of the surface; with a mask, of its masked points only. Surface indices.
inline std::vector<std::size_t> sample_keypoints(CloudFeatures& out, float keypoint_radius, float dense_radius,
                                                 const std::vector<std::uint32_t>* keypoint_mask) {
  std::vector<std::size_t> candidates;
  if (!keypoint_mask) {
    out.dense = uniform_sample(out.surface.points, dense_radius);
    return uniform_sample(out.surface.points, keypoint_radius);
  }
  std::vector<std::size_t> masked;
  for (std::size_t k = 0; k < out.surface_index.size(); ++k)
    if ((*keypoint_mask)[out.surface_index[k]] != 0) masked.push_back(k);
  const Eigen::Matrix3Xf mp = select_points(out.surface, masked).points;
  for (std::size_t j : uniform_sample(mp, dense_radius)) out.dense.push_back(masked[j]);
  for (std::size_t j : uniform_sample(mp, keypoint_radius)) candidates.push_back(masked[j]);
  return candidates;
}

}  // namespace pcl_detail

/// What a descriptor computes from (extract_features with a descriptor type): PCL clouds ready for one of PCL's
/// estimators (setInputCloud, setSearchSurface, setInputNormals, setSearchMethod, setRadiusSearch, as
/// ShotDescriptor passes them), made once per cloud.
template <class PointT>
struct DescriptorInput {
  typename ::pcl::PointCloud<PointT>::ConstPtr keypoints;       ///< the points to describe, one descriptor each
  ::pcl::PointCloud<::pcl::Normal>::ConstPtr keypoint_normals;  ///< their unit normals, turned towards the sensor
  /// The surface points within `radius` of a keypoint (and some a little farther): the supports; with
  /// FeatureParams::mask_support, the masked points among them.
  typename ::pcl::PointCloud<PointT>::ConstPtr surface;
  ::pcl::PointCloud<::pcl::Normal>::ConstPtr surface_normals;  ///< their unit normals, turned towards the sensor
  /// A radius search over `surface`: with FeatureParams::grid_search a GridRadiusSearch that has searched every
  /// keypoint's neighbourhood at `radius` already (PCL's estimators then get it without a search), else PCL's
  /// KD tree.
  typename ::pcl::search::Search<PointT>::Ptr search;
  float radius = 0.0f;  ///< the descriptor's support radius [m], resolved (see is_descriptor_type)
  int num_threads = 0;  ///< FeatureParams::num_threads (0 = all cores)
};

/// The descriptor concept of extract_features(): a type D (ShotDescriptor is one; examples/04_custom_descriptor.cpp
/// plugs in PCL's FPFH) with
///   - `std::size_t dim() const`: floats per descriptor, > 0;
///   - `float support_radius() const`: the neighbourhood a descriptor reads [m], > 0, or -k: k times the measured
///     cloud resolution (as FeatureParams' radii);
///   - `DescriptorMatrix compute(const DescriptorInput<PointT>& in) const` for the point types it takes (a template,
///     or one overload per type): one row of dim() values per point of in.keypoints, in their order. A row with a
///     NaN or infinite value, or all zeros, says that keypoint has no descriptor: it is dropped and counted
///     (CloudFeatures::dropped_descriptors).
///
/// is_descriptor_type checks the first two (it does not know the point type); extract_features checks compute()
/// for the cloud's point type when it is compiled. compute() is called once per cloud, on the calling thread; it
/// may use in.num_threads threads. Descriptors are compared by squared Euclidean distance (LNBNN,
/// MatchParams::max_sq_dist), so a descriptor whose scale differs from SHOT's (rows of about unit length) either
/// scales its rows or comes with its own MatchParams.
template <class D, class = void>
struct is_descriptor_type : std::false_type {};
template <class D>
struct is_descriptor_type<D, std::void_t<decltype(std::size_t(std::declval<const D&>().dim())),
                                         decltype(float(std::declval<const D&>().support_radius()))>> : std::true_type {
};
template <class D>
inline constexpr bool is_descriptor_type_v = is_descriptor_type<D>::value;

/// SHOT (Tombari et al. 2010; 352-D) or SHOT-colour (1344-D) as a descriptor type: PCL's SHOTEstimationOMP or
/// SHOTColorEstimationOMP over the supports, their local frames turned by the oriented normals where
/// orient_lrf_by_normal. extract_features() without a descriptor type computes ShotDescriptor::from(params).
struct ShotDescriptor {
  float radius = 0.02f;              ///< support radius [m] (-k: k times the cloud resolution)
  bool color = false;                ///< SHOT-colour (needs a point type with RGB) instead of SHOT
  bool orient_lrf_by_normal = true;  ///< see FeatureParams::orient_lrf_by_normal
  /// The SHOT of FeatureParams' shot_radius, color and orient_lrf_by_normal.
  static ShotDescriptor from(const FeatureParams& p) { return {p.shot_radius, p.color, p.orient_lrf_by_normal}; }
  std::size_t dim() const { return color ? 1344 : 352; }
  float support_radius() const { return radius; }
  /// @throws c2f::invalid_argument for SHOT-colour on a point type without RGB
  template <class PointT>
  DescriptorMatrix compute(const DescriptorInput<PointT>& in) const;
};

namespace pcl_detail {

/// The supports of the candidates (surface indices) as PCL clouds, with the radius search over them (see
/// DescriptorInput). The search surface is a superset of every point within `radius` of a keypoint, so each
/// descriptor sees the same neighbours as on the whole surface, and the search is built over a fraction of a scene.
template <class PointT>
DescriptorInput<PointT> descriptor_input(const ::pcl::PointCloud<PointT>& cloud, const CloudFeatures& out,
                                         const ::pcl::PointCloud<::pcl::Normal>& normals,
                                         const std::vector<std::size_t>& candidates, const FeatureParams& params,
                                         float radius, const std::vector<std::uint32_t>* keypoint_mask) {
  using Cloud = ::pcl::PointCloud<PointT>;
  using Normals = ::pcl::PointCloud<::pcl::Normal>;
  std::vector<std::size_t> support = points_near(out.surface.points, candidates, radius);
  if (keypoint_mask && params.mask_support)
    support.erase(std::remove_if(support.begin(), support.end(),
                                 [&](std::size_t k) { return (*keypoint_mask)[out.surface_index[k]] == 0; }),
                  support.end());
  typename Cloud::Ptr surface(new Cloud), keys(new Cloud);
  Normals::Ptr surface_normals(new Normals), key_normals(new Normals);
  surface->reserve(support.size());
  surface_normals->reserve(support.size());
  for (std::size_t k : support) {
    surface->push_back(cloud[out.surface_index[k]]);
    surface_normals->push_back(normals[out.surface_index[k]]);
  }
  keys->reserve(candidates.size());
  key_normals->reserve(candidates.size());
  for (std::size_t k : candidates) {
    keys->push_back(cloud[out.surface_index[k]]);
    key_normals->push_back(normals[out.surface_index[k]]);
  }
  DescriptorInput<PointT> in;
  if (params.grid_search) {
    auto grid = std::make_shared<GridRadiusSearch<PointT>>(radius);
    grid->setInputCloud(surface);
    grid->cache(*keys, radius, std::size_t(std::max(0, params.num_threads)));
    in.search = grid;
  } else {
    auto tree = std::make_shared<::pcl::search::KdTree<PointT>>();
    tree->setInputCloud(surface);  // an estimator given in.surface keeps it; one given another surface rebuilds it
    in.search = tree;
  }
  in.keypoints = keys, in.keypoint_normals = key_normals;
  in.surface = surface, in.surface_normals = surface_normals;
  in.radius = radius;
  in.num_threads = params.num_threads;
  return in;
}

/// SHOT's local frames, each turned by a half turn about x where its z axis disagrees with the keypoint's oriented
/// normal (FeatureParams::orient_lrf_by_normal).
template <class PointT>
::pcl::PointCloud<::pcl::ReferenceFrame>::Ptr oriented_frames(const DescriptorInput<PointT>& in) {
  ::pcl::PointCloud<::pcl::ReferenceFrame>::Ptr frames(new ::pcl::PointCloud<::pcl::ReferenceFrame>);
  ::pcl::SHOTLocalReferenceFrameEstimationOMP<PointT, ::pcl::ReferenceFrame> lrf;
  lrf.setNumberOfThreads(unsigned(std::max(0, in.num_threads)));
  lrf.setRadiusSearch(in.radius);
  lrf.setSearchMethod(in.search);
  lrf.setInputCloud(in.keypoints);
  lrf.setSearchSurface(in.surface);
  lrf.compute(*frames);
  for (std::size_t k = 0; k < frames->size() && k < in.keypoint_normals->size(); ++k) {
    float* y = (*frames)[k].y_axis;
    float* z = (*frames)[k].z_axis;
    const auto& n = (*in.keypoint_normals)[k];
    if (z[0] * n.normal_x + z[1] * n.normal_y + z[2] * n.normal_z < 0.0f)
      for (int c = 0; c < 3; ++c) {  // the frame stays right-handed
        z[c] = -z[c];
        y[c] = -y[c];
      }
  }
  return frames;
}

/// The candidates' descriptors that are finite and not all zero (no neighbours: says nothing) as out.descriptors
/// and out.keypoints; the others counted in out.dropped_descriptors.
/// @throws c2f::invalid_argument when `rows` is not one row of `dim` per candidate
inline void keep_valid_rows(DescriptorMatrix&& rows, std::size_t dim, const std::vector<std::size_t>& candidates,
                            CloudFeatures& out) {
  if (candidates.empty() && rows.rows() == 0) return;  // nothing to describe: any empty matrix will do
  ::c2f::detail::require(std::size_t(rows.rows()) == candidates.size() && std::size_t(rows.cols()) == dim,
                         "extract_features: the descriptor type gave ", rows.rows(), " x ", rows.cols(), " values for ",
                         candidates.size(), " keypoints of dimension ", dim);
  std::vector<std::size_t> kept;
  for (std::size_t k = 0; k < candidates.size(); ++k) {
    const float* row = rows.row(Eigen::Index(k)).data();
    bool ok = true;
    float sum = 0.0f;
    for (std::size_t j = 0; j < dim && ok; ++j) {
      ok = std::isfinite(row[j]);
      sum += std::abs(row[j]);
    }
    if (ok && sum > 0.0f) kept.push_back(k);
  }
  out.dropped_descriptors = candidates.size() - kept.size();
  for (std::size_t r = 0; r < kept.size(); ++r) {  // the kept rows moved up in place (kept[r] >= r)
    out.keypoints.push_back(candidates[kept[r]]);
    if (kept[r] != r) rows.row(Eigen::Index(r)) = rows.row(Eigen::Index(kept[r]));
  }
  rows.conservativeResize(Eigen::Index(kept.size()), Eigen::Index(dim));  // row-major: the first rows stay
  out.descriptors = std::move(rows);
}

}  // namespace pcl_detail

template <class PointT>
DescriptorMatrix ShotDescriptor::compute(const DescriptorInput<PointT>& in) const {
  ::pcl::PointCloud<::pcl::ReferenceFrame>::Ptr frames;
  if (orient_lrf_by_normal) frames = pcl_detail::oriented_frames(in);
  auto run = [&](auto& est, auto& result) {  // SHOT and SHOT-colour take the same inputs
    est.setRadiusSearch(in.radius);
    est.setSearchMethod(in.search);
    est.setInputCloud(in.keypoints);
    est.setInputNormals(in.surface_normals);
    est.setSearchSurface(in.surface);
    if (frames) est.setInputReferenceFrames(frames);
    est.compute(result);
    DescriptorMatrix rows(Eigen::Index(result.size()), Eigen::Index(dim()));
    for (std::size_t k = 0; k < result.size(); ++k)
      std::copy(result[k].descriptor, result[k].descriptor + dim(), rows.row(Eigen::Index(k)).data());
    return rows;
  };
  const unsigned threads = unsigned(std::max(0, in.num_threads));
  if (!color) {
    ::pcl::SHOTEstimationOMP<PointT, ::pcl::Normal, ::pcl::SHOT352> est(threads);
    ::pcl::PointCloud<::pcl::SHOT352> shot;
    return run(est, shot);
  }
  if constexpr (::pcl::traits::has_color_v<PointT>) {
    // PCL's constructor takes (describe_shape, describe_color, nr_threads): both parts, and the threads
    ::pcl::SHOTColorEstimationOMP<PointT, ::pcl::Normal, ::pcl::SHOT1344> est(true, true, threads);
    ::pcl::PointCloud<::pcl::SHOT1344> shot_color;
    return run(est, shot_color);
  } else {
    ::c2f::detail::throw_invalid("extract_features: SHOT-colour needs a point type with RGB");
  }
}

namespace pcl_detail {
/// What D's `compute(const DescriptorInput<PointT>&) const` gives.
template <class D, class PointT>
using compute_result_t = decltype(std::declval<const D&>().compute(std::declval<const DescriptorInput<PointT>&>()));
/// True when D has `compute(const DescriptorInput<PointT>&) const` giving a DescriptorMatrix.
template <class D, class PointT, class = void>
struct computes_for : std::false_type {};
template <class D, class PointT>
struct computes_for<D, PointT, std::void_t<compute_result_t<D, PointT>>>
    : std::is_convertible<compute_result_t<D, PointT>, DescriptorMatrix> {};
template <class D, class PointT>
inline constexpr bool computes_for_v = computes_for<D, PointT>::value;

/// extract_features with a descriptor type; `radius_name` names its support radius in the messages.
template <class PointT, class Descriptor>
CloudFeatures extract_described(const ::pcl::PointCloud<PointT>& cloud, const FeatureParams& params,
                                const Descriptor& descriptor, const std::vector<std::uint32_t>* keypoint_mask,
                                const char* radius_name) {
  ::c2f::detail::require(!keypoint_mask || keypoint_mask->size() == cloud.size(), "extract_features: the mask has ",
                         keypoint_mask ? keypoint_mask->size() : 0, " entries for ", cloud.size(), " points");
  ::c2f::detail::require(
      params.edge_normal_radius_px >= 0 && params.edge_normal_radius_px <= 1000 && params.edge_normal_distance > 0.0f,
      "extract_features: edge_normal_radius_px must be in [0, 1000] and edge_normal_distance > 0");
  const auto dim_given = descriptor.dim();  // checked before it is a size: a signed -1 is refused, not wrapped
  ::c2f::detail::require(dim_given > 0, "extract_features: the descriptor type's dim() is ", dim_given);
  const std::size_t dim = std::size_t(dim_given);
  CloudFeatures out;
  auto t0 = ::c2f::detail::Clock::now();
  const FinitePoints finite = finite_points(cloud, "the cloud");
  // the resolution costs a KD tree over the whole cloud: measured only when a radius is given in it
  const float support = float(descriptor.support_radius());
  if (params.normal_radius < 0 || params.keypoint_radius < 0 || support < 0 || params.dense_radius < 0)
    out.resolution = cloud_resolution(finite.points);
  ::pcl::PointCloud<::pcl::Normal> normals = cloud_normals(cloud, finite, params, out.resolution);
  oriented_surface(cloud, finite, normals, out);
  out.normals_ms = ::c2f::detail::ms_since(t0);

  t0 = ::c2f::detail::Clock::now();
  const float kr = resolve_radius(params.keypoint_radius, out.resolution, "keypoint_radius");
  const float sr = resolve_radius(support, out.resolution, radius_name);
  const float dr = resolve_radius(params.dense_radius, out.resolution, "dense_radius");
  const std::vector<std::size_t> candidates = sample_keypoints(out, kr, dr, keypoint_mask);
  out.keypoints_ms = ::c2f::detail::ms_since(t0);
  const std::uint64_t cost = std::uint64_t(candidates.size()) * dim * sizeof(float);
  ::c2f::detail::require(cost <= params.max_descriptor_bytes, "extract_features: a keypoint radius of ", kr, " gives ",
                         candidates.size(), " keypoints of ", out.surface.points.cols(),
                         " points, whose descriptors would take ", cost >> 20,
                         " MB (FeatureParams::max_descriptor_bytes: ", params.max_descriptor_bytes >> 20,
                         " MB); use a larger keypoint radius");

  t0 = ::c2f::detail::Clock::now();
  const DescriptorInput<PointT> in = descriptor_input(cloud, out, normals, candidates, params, sr, keypoint_mask);
  keep_valid_rows(descriptor.compute(in), dim, candidates, out);
  out.descriptors_ms = ::c2f::detail::ms_since(t0);
  ::c2f::detail::require(!out.keypoints.empty() || keypoint_mask,
                         "extract_features: no keypoint got a valid descriptor (", candidates.size(), " keypoints, ",
                         radius_name, " ", sr, " m): the cloud has too few points");
  return out;
}
}  // namespace pcl_detail

/// Normals, keypoints and the descriptors of `descriptor` (a type of the descriptor concept, is_descriptor_type) of
/// a cloud of PointT: the normals and keypoints of FeatureParams, each keypoint's support the surface within the
/// descriptor's support_radius().
/// @param keypoint_mask optional, one per input point: keypoints (and descriptors) only where it is non-zero,
///        e.g. the segment labels, so that no descriptor is computed on the table; descriptors see the whole
///        surface, or with FeatureParams::mask_support the masked points only
/// @throws c2f::invalid_argument when the cloud has no finite point, too few points for a descriptor, a radius is
///         not positive, edge_normal_radius_px / edge_normal_distance are out of range, dim() is not positive, the
///         descriptors would take more than max_descriptor_bytes, or the descriptor type gives other than one row of
///         dim() per keypoint
template <class PointT, class Descriptor, std::enable_if_t<is_descriptor_type_v<Descriptor>, int> = 0>
CloudFeatures extract_features(const ::pcl::PointCloud<PointT>& cloud, const FeatureParams& params,
                               const Descriptor& descriptor,
                               const std::vector<std::uint32_t>* keypoint_mask = nullptr) {
  static_assert(pcl_detail::computes_for_v<Descriptor, PointT>,
                "c2f: the descriptor type needs DescriptorMatrix compute(const DescriptorInput<PointT>&) const for "
                "this point type (see is_descriptor_type)");
  return pcl_detail::extract_described(cloud, params, descriptor, keypoint_mask, "the descriptor's support_radius");
}

/// Normals, keypoints and SHOT descriptors (ShotDescriptor::from(params)) of a cloud of PointT (x, y, z, and RGB for
/// `color`); see extract_features with a descriptor type.
template <class PointT>
CloudFeatures extract_features(const ::pcl::PointCloud<PointT>& cloud, const FeatureParams& params = {},
                               const std::vector<std::uint32_t>* keypoint_mask = nullptr) {
  return pcl_detail::extract_described(cloud, params, ShotDescriptor::from(params), keypoint_mask, "shot_radius");
}

/// The dense model (ICP, verification) of extracted features: the dense points with their normals.
inline PointNormalCloud dense_surface(const CloudFeatures& f) { return select_points(f.surface, f.dense); }

/// Keypoints (positions and normals) of extracted features, for FeatureDatabaseBuilder::add_surface.
inline PointNormalCloud keypoint_cloud(const CloudFeatures& f) { return select_points(f.surface, f.keypoints); }

}  // namespace c2f::pcl_adapter
