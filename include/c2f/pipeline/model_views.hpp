#pragma once
/// @file
/// Training views of a complete 3D model: a point model (no faces, no colour, its origin anywhere) or the
/// vertices of a mesh is seen from a sphere of viewpoints by a virtual pinhole camera, each view rendered
/// as a depth image by surfel splatting (every point a small disc on its tangent plane; the discs that lie
/// within a disc's radius of the nearest one at a pixel are blended, weighted by how close the pixel lies to
/// their centres, as in Zwicker et al.'s surface splatting without the screen-space filter). Each view is
/// then one trained surface, as if a camera had recorded it: the same normals, keypoints and descriptors
/// as a recorded view.
///
/// Conventions as the rest of c2f: camera x right, y down, z forward; pixel (u, v) looks along
/// ((u - cx) / fx, (v - cy) / fy, 1); `T_view_model` maps model coordinates into the view's camera frame.

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/registration/ppf.hpp"
#include "c2f/search/kdtree_index.hpp"

namespace c2f {

/// A pinhole camera [pixels].
struct PinholeCamera {
  int width = 640, height = 480;
  double fx = 525.0, fy = 525.0, cx = 319.5, cy = 239.5;
};

/// Parameters of render_model_views().
struct ModelViewParams {
  /// Viewpoints, spread evenly over the sphere around the model (a Fibonacci lattice). 42 views put
  /// neighbouring viewpoints ~32 degrees apart (docs/tuning.md: the views measured).
  std::size_t num_views = 42;
  PinholeCamera camera;  ///< the virtual sensor (a Kinect-like VGA camera by default)
  /// Distance of the camera from the model's centre [m]; 0: max(min_distance, 2.5 x the model's diameter).
  double distance = 0.0;
  double min_distance = 0.5;  ///< [m] the nearest a depth camera sees sharply
  /// Each point's disc radius is this many times the distance to its `radius_neighbour`-th nearest point:
  /// 1 closes the gaps of an even sampling.
  double radius_scale = 1.0;
  int radius_neighbour = 4;      ///< which neighbour sets a disc's radius (1 = the nearest)
  int normal_neighbours = 12;    ///< points whose plane is a point's normal, when the model has none
  float min_view_cosine = 0.1f;  ///< discs seen more edge-on than this (|n . ray|) are not drawn
  std::size_t num_threads = 0;   ///< 0 = all cores; views never depend on it
};

/// One rendered view: depth and normal per pixel, row-major (NaN where nothing is seen).
struct ModelView {
  PinholeCamera camera;
  Eigen::Matrix4f T_view_model = Eigen::Matrix4f::Identity();  ///< model -> view camera (rigid)
  std::vector<float> depth;                                    ///< z [m], width x height
  std::vector<Eigen::Vector3f> normals;  ///< unit, camera frame, facing the camera; NaN where no depth
  std::vector<Eigen::Vector3f> colours;  ///< RGB in [0, 1] per pixel where the model has colours, else empty
  /// The camera-frame point of pixel (u, v) (NaN where no depth).
  Eigen::Vector3f point(int u, int v) const {
    const float z = depth[std::size_t(v) * std::size_t(camera.width) + std::size_t(u)];
    return {float((u - camera.cx) / camera.fx) * z, float((v - camera.cy) / camera.fy) * z, z};
  }
  std::size_t valid_pixels() const {
    return std::size_t(std::count_if(depth.begin(), depth.end(), [](float z) { return std::isfinite(z); }));
  }
};

/// `n` unit directions spread evenly over the sphere (a Fibonacci lattice; the same for the same n).
/// @throws c2f::invalid_argument when n == 0
inline std::vector<Eigen::Vector3f> sphere_directions(std::size_t n) {
  detail::require(n > 0, "sphere_directions: n must be > 0");
  std::vector<Eigen::Vector3f> out(n);
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = n == 1 ? 1.0 : 1.0 - 2.0 * (double(i) + 0.5) / double(n);
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z)), a = golden * double(i);
    out[i] = Eigen::Vector3d(r * std::cos(a), r * std::sin(a), z).cast<float>();
  }
  return out;
}

/// What render_model_views() measured of a point model.
struct PointModelGeometry {
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();  ///< centre of the bounding box (model frame) [m]
  double diameter = 0.0;                             ///< largest distance between two points [m] (approximate)
  double spacing = 0.0;                              ///< median distance of a point to its nearest neighbour [m]
  std::vector<float> radius;                         ///< each point's disc radius [m]
};

namespace detail {

/// k nearest neighbours of every point (the point itself excluded), sorted; `sq` their squared distances.
inline void point_neighbours(const Eigen::Matrix3Xf& points, int k, std::vector<std::size_t>& idx,
                             std::vector<float>& sq, std::size_t threads) {
  const std::size_t n = std::size_t(points.cols()), kk = std::size_t(k) + 1;
  const KdTreeIndex tree(make_view(points));
  idx.assign(n * kk, invalid_index);
  sq.assign(n * kk, std::numeric_limits<float>::infinity());
  parallel_for(n, threads, [&](std::size_t i) {
    tree.knn_search(points.col(Eigen::Index(i)).data(), std::min(kk, n), &idx[i * kk], &sq[i * kk]);
  });
}

/// Unoriented PCA normals from each point's `k` nearest neighbours (the eigenvector of the smallest
/// eigenvalue of their covariance); the renderer turns each towards the camera.
inline Eigen::Matrix3Xf pca_normals(const Eigen::Matrix3Xf& points, const std::vector<std::size_t>& idx, int k,
                                    std::size_t threads) {
  const std::size_t n = std::size_t(points.cols()), kk = std::size_t(k) + 1;
  Eigen::Matrix3Xf normals(3, points.cols());
  parallel_for(n, threads, [&](std::size_t i) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    int m = 0;
    for (std::size_t j = 0; j < kk; ++j)
      if (idx[i * kk + j] != invalid_index) mean += points.col(Eigen::Index(idx[i * kk + j])).cast<double>(), ++m;
    mean /= double(std::max(m, 1));
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (std::size_t j = 0; j < kk; ++j)
      if (idx[i * kk + j] != invalid_index) {
        const Eigen::Vector3d d = points.col(Eigen::Index(idx[i * kk + j])).cast<double>() - mean;
        cov += d * d.transpose();
      }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    normals.col(Eigen::Index(i)) = es.eigenvectors().col(0).cast<float>();
  });
  return normals;
}

}  // namespace detail

/// Measures a point model for rendering: its centre, diameter, spacing and each point's disc radius.
/// @throws c2f::invalid_argument when the model has fewer than radius_neighbour + 1 points or a point is not finite
inline PointModelGeometry measure_point_model(const Eigen::Matrix3Xf& points, const ModelViewParams& params = {}) {
  const char* fn = "measure_point_model: ";
  detail::require(params.radius_neighbour >= 1 && params.radius_scale > 0.0, fn,
                  "radius_neighbour must be >= 1 and radius_scale > 0");
  detail::require(points.cols() > params.radius_neighbour, fn, "the model has ", points.cols(), " points; at least ",
                  params.radius_neighbour + 1, " are needed");
  detail::require(points.allFinite(), fn, "a point is NaN or infinite");
  PointModelGeometry g;
  const Eigen::Vector3f lo = points.rowwise().minCoeff(), hi = points.rowwise().maxCoeff();
  g.centre = 0.5f * (lo + hi);
  g.diameter = approximate_diameter(points);
  std::vector<std::size_t> idx;
  std::vector<float> sq;
  const int k = params.radius_neighbour;
  detail::point_neighbours(points, k, idx, sq, params.num_threads);
  const std::size_t n = std::size_t(points.cols()), kk = std::size_t(k) + 1;
  std::vector<float> nearest(n);
  g.radius.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    nearest[i] = std::sqrt(sq[i * kk + 1]);
    g.radius[i] = float(params.radius_scale) * std::sqrt(sq[i * kk + std::size_t(k)]);
  }
  std::vector<float> sorted = nearest;
  std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(n / 2), sorted.end());
  g.spacing = sorted[n / 2];
  // a lone point far from the rest would draw a huge disc, a duplicate none: keep radii near the median's
  std::vector<float> radii = g.radius;
  std::nth_element(radii.begin(), radii.begin() + std::ptrdiff_t(n / 2), radii.end());
  const float median = radii[n / 2];
  for (float& r : g.radius) r = std::clamp(r, 0.5f * median, 2.0f * median);
  return g;
}

/// The camera pose T_view_model looking at `centre` from direction `dir` (unit, model frame) at `distance`.
inline Eigen::Matrix4f look_at_model(const Eigen::Vector3f& centre, const Eigen::Vector3f& dir, float distance) {
  const Eigen::Vector3f eye = centre + distance * dir;
  const Eigen::Vector3f z = (centre - eye).normalized();
  const Eigen::Vector3f helper = std::abs(z.z()) < 0.9f ? Eigen::Vector3f::UnitZ() : Eigen::Vector3f::UnitX();
  const Eigen::Vector3f x = helper.cross(z).normalized(), y = z.cross(x);
  Eigen::Matrix3f R_model_view;
  R_model_view << x, y, z;
  Eigen::Isometry3f T_model_view = Eigen::Isometry3f::Identity();
  T_model_view.linear() = R_model_view;
  T_model_view.translation() = eye;
  return T_model_view.inverse().matrix();
}

namespace detail {
/// A surfel in the view's frame with its pixel box, and the model point it came from.
struct SplatDisc {
  Eigen::Vector3f p, n;
  float r;
  int u0, u1, v0, v1;
  Eigen::Index i;
};

/// The discs a view sees: in front of the camera, facing it (normals turned towards it) by at least
/// min_view_cosine, their box clipped to the image and not empty.
inline std::vector<SplatDisc> visible_discs(const Eigen::Matrix3Xf& points, const Eigen::Matrix3Xf& normals,
                                            const std::vector<float>& radius, const Eigen::Matrix4f& T_view_model,
                                            const PinholeCamera& cam, float min_view_cosine) {
  const int w = cam.width, h = cam.height;
  const Eigen::Isometry3f T(T_view_model);
  std::vector<SplatDisc> discs;
  discs.reserve(std::size_t(points.cols()));
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Vector3f p = T * Eigen::Vector3f(points.col(i));
    Eigen::Vector3f n = T.linear() * Eigen::Vector3f(normals.col(i));
    const float r = radius[std::size_t(i)];
    if (p.z() - r <= 1e-3f) continue;
    if (n.dot(p) > 0) n = -n;  // face the camera
    if (std::abs(n.dot(p.normalized())) < min_view_cosine) continue;
    const double u = cam.fx * p.x() / p.z() + cam.cx, v = cam.fy * p.y() / p.z() + cam.cy;
    const double ru = cam.fx * r / (p.z() - r), rv = cam.fy * r / (p.z() - r);
    const int u0 = std::max(0, int(std::ceil(u - ru))), u1 = std::min(w - 1, int(std::floor(u + ru)));
    const int v0 = std::max(0, int(std::ceil(v - rv))), v1 = std::min(h - 1, int(std::floor(v + rv)));
    if (u0 > u1 || v0 > v1) continue;
    discs.push_back({p, n, r, u0, u1, v0, v1, i});
  }
  return discs;
}

/// The depth where pixel (u, v)'s ray meets a disc, or inf; `d2` the squared distance from its centre.
inline float disc_hit(const SplatDisc& d, const PinholeCamera& cam, int u, int v, float& d2) {
  const float inf = std::numeric_limits<float>::infinity();
  const Eigen::Vector3f ray(float((u - cam.cx) / cam.fx), float((v - cam.cy) / cam.fy), 1.0f);
  const float denom = d.n.dot(ray);
  if (std::abs(denom) < 1e-6f) return inf;
  const float z = d.n.dot(d.p) / denom;
  d2 = (z * ray - d.p).squaredNorm();
  return d2 <= d.r * d.r && z > 0 ? z : inf;
}
}  // namespace detail

/// Renders one view of a point model with normals (any orientation: each disc is turned to the camera)
/// and per-point disc radii by surfel splatting; colours (3 x N RGB in [0, 1], or empty) are blended as
/// the normals are.
/// @throws c2f::invalid_argument when sizes differ or the camera is invalid
inline ModelView splat_view(const Eigen::Matrix3Xf& points, const Eigen::Matrix3Xf& normals,
                            const std::vector<float>& radius, const Eigen::Matrix4f& T_view_model,
                            const PinholeCamera& cam, float min_view_cosine = 0.1f,
                            const Eigen::Matrix3Xf& colours = Eigen::Matrix3Xf()) {
  const char* fn = "splat_view: ";
  detail::require(normals.cols() == points.cols() && radius.size() == std::size_t(points.cols()) &&
                      (colours.cols() == 0 || colours.cols() == points.cols()),
                  fn, "points, normals, radii and colours differ in number");
  detail::require(cam.width > 0 && cam.height > 0 && cam.fx > 0 && cam.fy > 0, fn, "the camera is invalid");
  ModelView view;
  view.camera = cam;
  view.T_view_model = T_view_model;
  const std::size_t w = std::size_t(cam.width), h = std::size_t(cam.height);
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<detail::SplatDisc> discs =
      detail::visible_discs(points, normals, radius, T_view_model, cam, min_view_cosine);
  std::vector<float> front(w * h, inf);
  for (const detail::SplatDisc& d : discs)  // pass 1: the nearest disc of every pixel
    for (int v = d.v0; v <= d.v1; ++v)
      for (int u = d.u0; u <= d.u1; ++u) {
        float d2 = 0;
        const float z = detail::disc_hit(d, cam, u, v, d2);
        float& f = front[std::size_t(v) * w + std::size_t(u)];
        if (z < f) f = z;
      }
  // pass 2: blend the discs within their radius of the front, weight 1 - (d / r)^2
  std::vector<float> wsum(w * h, 0.0f), zsum(w * h, 0.0f);
  std::vector<Eigen::Vector3f> nsum(w * h, Eigen::Vector3f::Zero()), csum;
  const bool coloured = colours.cols() > 0;
  if (coloured) csum.assign(w * h, Eigen::Vector3f::Zero());
  for (const detail::SplatDisc& d : discs)
    for (int v = d.v0; v <= d.v1; ++v)
      for (int u = d.u0; u <= d.u1; ++u) {
        const std::size_t k = std::size_t(v) * w + std::size_t(u);
        float d2 = 0;
        const float z = detail::disc_hit(d, cam, u, v, d2);
        if (!(z <= front[k] + d.r)) continue;
        const float wt = std::max(1e-3f, 1.0f - d2 / (d.r * d.r));
        wsum[k] += wt, zsum[k] += wt * z, nsum[k] += wt * d.n;
        if (coloured) csum[k] += wt * colours.col(d.i);
      }
  view.depth.assign(w * h, nan);
  view.normals.assign(w * h, Eigen::Vector3f::Constant(nan));
  if (coloured) view.colours.assign(w * h, Eigen::Vector3f::Zero());
  for (std::size_t k = 0; k < w * h; ++k)
    if (wsum[k] > 0 && nsum[k].norm() > 1e-6f) {
      view.depth[k] = zsum[k] / wsum[k];
      view.normals[k] = nsum[k].normalized();
      if (coloured) view.colours[k] = (csum[k] / wsum[k]).cwiseMax(0.0f).cwiseMin(1.0f);
    }
  return view;
}

/// Renders the views of a complete point model one at a time (a VGA view holds ~5 MB): the model is
/// measured and its normals estimated once, then render(i) splats the i-th viewpoint of a sphere around
/// the model's centre.
class ModelViewRenderer {
 public:
  /// @param points  3 x N model points [m], model frame
  /// @param normals 3 x N normals (any orientation), or empty: estimated from the points (PCA)
  /// @param colours 3 x N RGB in [0, 1], or empty: views without colour
  /// @throws c2f::invalid_argument on too few points, NaN, mismatched sizes or bad parameters
  explicit ModelViewRenderer(Eigen::Matrix3Xf points, Eigen::Matrix3Xf normals = Eigen::Matrix3Xf(),
                             const ModelViewParams& params = {}, Eigen::Matrix3Xf colours = Eigen::Matrix3Xf())
      : points_(std::move(points)), normals_(std::move(normals)), colours_(std::move(colours)), params_(params) {
    const char* fn = "ModelViewRenderer: ";
    detail::require(params.num_views > 0, fn, "num_views must be > 0");
    detail::require(normals_.cols() == 0 || normals_.cols() == points_.cols(), fn, "points has ", points_.cols(),
                    " columns but normals has ", normals_.cols());
    detail::require(colours_.cols() == 0 || colours_.cols() == points_.cols(), fn, "points has ", points_.cols(),
                    " columns but colours has ", colours_.cols());
    detail::require(params.normal_neighbours >= 3, fn, "normal_neighbours must be >= 3");
    detail::require(params.distance >= 0.0 && params.min_distance > 0.0 && std::isfinite(params.distance), fn,
                    "distance must be >= 0 and min_distance > 0");
    detail::require(params.camera.width > 0 && params.camera.height > 0 && params.camera.width <= 8192 &&
                        params.camera.height <= 8192 && params.camera.fx > 0 && params.camera.fy > 0,
                    fn, "the camera must be 1..8192 pixels wide and high with focal lengths > 0");
    geometry_ = measure_point_model(points_, params);
    if (normals_.cols() == 0 || !normals_.allFinite()) {
      std::vector<std::size_t> idx;
      std::vector<float> sq;
      const int k = std::min<int>(params.normal_neighbours, int(points_.cols()) - 1);
      detail::point_neighbours(points_, k, idx, sq, params.num_threads);
      normals_ = detail::pca_normals(points_, idx, k, params.num_threads);
    }
    distance_ =
        float(params.distance > 0.0 ? params.distance : std::max(params.min_distance, 2.5 * geometry_.diameter));
    directions_ = sphere_directions(params.num_views);
  }
  std::size_t size() const { return directions_.size(); }
  const PointModelGeometry& geometry() const { return geometry_; }
  float distance() const { return distance_; }  ///< of the camera from the model's centre [m]
  /// The pose of view i: model -> view camera.
  Eigen::Matrix4f pose(std::size_t i) const { return look_at_model(geometry_.centre, directions_.at(i), distance_); }
  /// Renders view i (thread-safe).
  ModelView render(std::size_t i) const {
    return splat_view(points_, normals_, geometry_.radius, pose(i), params_.camera, params_.min_view_cosine, colours_);
  }

 private:
  Eigen::Matrix3Xf points_, normals_, colours_;
  ModelViewParams params_;
  PointModelGeometry geometry_;
  float distance_ = 0.0f;
  std::vector<Eigen::Vector3f> directions_;
};

/// Every view of a complete point model at once (ModelViewRenderer::render for each viewpoint).
/// @throws c2f::invalid_argument as ModelViewRenderer
inline std::vector<ModelView> render_model_views(const Eigen::Matrix3Xf& points,
                                                 const Eigen::Matrix3Xf& normals = Eigen::Matrix3Xf(),
                                                 const ModelViewParams& params = {},
                                                 const Eigen::Matrix3Xf& colours = Eigen::Matrix3Xf()) {
  const ModelViewRenderer r(points, normals, params, colours);
  std::vector<ModelView> views(r.size());
  detail::parallel_for(r.size(), params.num_threads, [&](std::size_t i) { views[i] = r.render(i); });
  return views;
}

/// How much of the sphere of directions a model's surface faces: the share of 42 directions d for which at
/// least 1% of the points have an outward normal n with n . d > 0.7 (normals from the points by PCA,
/// turned away from the bounding box's centre). A complete model of a closed object faces every direction
/// (1.0); one view of it, a scan from one side, about half of them. Used to tell a complete model, to be
/// seen from a sphere of viewpoints, from a recorded view, to be trained as it is.
/// @throws c2f::invalid_argument on fewer than 13 points or a non-finite point
inline double surface_coverage(const Eigen::Matrix3Xf& points, std::size_t num_threads = 0) {
  detail::require(points.cols() >= 13, "surface_coverage: the model has ", points.cols(),
                  " points; at least 13 are needed");
  detail::require(points.allFinite(), "surface_coverage: a point is NaN or infinite");
  std::vector<std::size_t> idx;
  std::vector<float> sq;
  detail::point_neighbours(points, 12, idx, sq, num_threads);
  Eigen::Matrix3Xf n = detail::pca_normals(points, idx, 12, num_threads);
  const Eigen::Vector3f centre = 0.5f * (points.rowwise().minCoeff() + points.rowwise().maxCoeff());
  for (Eigen::Index i = 0; i < n.cols(); ++i)
    if (n.col(i).dot(points.col(i) - centre) < 0) n.col(i) = -n.col(i);
  const std::vector<Eigen::Vector3f> dirs = sphere_directions(42);
  std::size_t faced = 0;
  for (const Eigen::Vector3f& d : dirs) {
    const Eigen::Index count = ((d.transpose() * n).array() > 0.7f).count();
    if (double(count) >= 0.01 * double(points.cols())) ++faced;
  }
  return double(faced) / double(dirs.size());
}

/// Feature radii that follow the models' size (the defaults of `c2f train`): SHOT's support is a quarter of the
/// models' median diameter (to the millimetre, within 1-10 cm): it sees a box's edges and corners, where a
/// smaller one sees a plane on every face; keypoints are a quarter of that apart, which keeps SHOT's cost per
/// segment about the same whatever the radius (a support holds ~r^2 points, a segment ~1/r^2 keypoints).
struct SizeRadii {
  double median_diameter = 0.0;  ///< [m]
  float shot_radius = 0.0f;      ///< [m]
  float keypoint_radius = 0.0f;  ///< [m]
};
/// @param diameters the models' diameters [m] (non-positive and non-finite ones are skipped)
/// @throws c2f::invalid_argument when none is left
inline SizeRadii radii_for_size(const std::vector<double>& diameters) {
  std::vector<double> d;
  for (double x : diameters)
    if (x > 0.0 && std::isfinite(x)) d.push_back(x);
  detail::require(!d.empty(), "radii_for_size: no model has a size to derive the radii from");
  std::nth_element(d.begin(), d.begin() + std::ptrdiff_t(d.size() / 2), d.end());
  auto mm = [](double x) { return float(std::max(1.0, std::round(x * 1000.0)) / 1000.0); };
  SizeRadii r;
  r.median_diameter = d[d.size() / 2];
  r.shot_radius = mm(std::clamp(0.25 * r.median_diameter, 0.01, 0.1));
  r.keypoint_radius = mm(r.shot_radius / 4.0);
  return r;
}

/// Metres per unit of a model given in unknown units: 1e-3 (millimetres) when its points span more than
/// `max_extent` units (10: no object to grasp is 10 m long), else 1.
inline double model_units(const Eigen::Matrix3Xf& points, double max_extent = 10.0) {
  if (points.cols() == 0) return 1.0;
  const double extent = double((points.rowwise().maxCoeff() - points.rowwise().minCoeff()).norm());
  return extent > max_extent ? 1e-3 : 1.0;
}

}  // namespace c2f
