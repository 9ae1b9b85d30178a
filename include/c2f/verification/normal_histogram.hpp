#pragma once
/// @file
/// The verifier of Section 3.3: a 2-D histogram over the (n_x, n_y) components of unit normals seen
/// from the camera (Eq. 6), normalised to sum 1 (Eq. 7), compared by histogram intersection
/// S(A, B) = sum_ij min(A_ij, B_ij) in [0, 1] (Eq. 8), between the posed model's visible points and
/// the scene segment. A histogram of normals cannot see a translation error, so verify_pose() also
/// measures geometric inlier ratios of the posed model against the segment.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/pose.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/indexed_cloud.hpp"

namespace c2f {

/// A normalised bins x bins histogram of normals' (n_x, n_y), both in [-1, 1] (Eq. 6-7).
/// `count` normals were counted; `mass` sums to 1 over the bins.
struct NormalHistogram {
  std::size_t bins = 20;     ///< bins per axis
  std::vector<double> mass;  ///< bins * bins shares, row n_x, column n_y; sum 1 (or all 0 when empty)
  std::size_t count = 0;     ///< normals counted
};

/// Histogram of the normals (3 x N, camera frame) flipped to face the camera at `viewpoint`, when given
/// their points; zero normals are skipped.
/// @throws c2f::invalid_argument when bins == 0 or points and normals differ in size
/// With `weights` (one per normal, >= 0) each normal counts with its weight. With `soft`, a normal's vote
/// is shared bilinearly between the nearest bin centres, so that a normal near a bin edge (a flat face:
/// every normal alike) does not move all its mass to the next bin under a tiny rotation; hard binning
/// (the paper's) otherwise.
inline NormalHistogram normal_histogram(const Eigen::Matrix3Xf& normals, std::size_t bins = 20,
                                        const Eigen::Matrix3Xf* points = nullptr,
                                        const Eigen::Vector3f& viewpoint = Eigen::Vector3f::Zero(),
                                        const std::vector<float>* weights = nullptr, bool soft = false) {
  detail::require(bins > 0, "normal_histogram: bins must be > 0");
  detail::require(!weights || weights->size() == std::size_t(normals.cols()), "normal_histogram: weights has ",
                  weights ? weights->size() : 0, " entries but there are ", normals.cols(), " normals");
  detail::require(!points || points->cols() == normals.cols(), "normal_histogram: points has ",
                  points ? points->cols() : 0, " columns but normals has ", normals.cols());
  NormalHistogram h;
  h.bins = bins;
  h.mass.assign(bins * bins, 0.0);
  double total = 0.0;
  for (Eigen::Index i = 0; i < normals.cols(); ++i) {
    Eigen::Vector3f n = normals.col(i);
    const float len = n.norm();
    if (!(len > 1e-6f) || !std::isfinite(len)) continue;
    n /= len;
    if (points && n.dot(viewpoint - points->col(i)) < 0.0f) n = -n;  // the sign a camera sees
    const double w = weights ? double((*weights)[std::size_t(i)]) : 1.0;
    if (!(w > 0.0)) continue;
    if (soft) {
      // bilinear vote between the two nearest bin centres per axis
      auto split = [&](float v, std::size_t& b0, double& f1) {
        const double x = std::clamp((double(v) + 1.0) * 0.5 * double(bins) - 0.5, 0.0, double(bins - 1));
        b0 = std::min(bins - 1, std::size_t(x));
        f1 = x - double(b0);
      };
      std::size_t bx, by;
      double fx, fy;
      split(n.x(), bx, fx);
      split(n.y(), by, fy);
      const std::size_t bx1 = std::min(bins - 1, bx + 1), by1 = std::min(bins - 1, by + 1);
      h.mass[bx * bins + by] += w * (1 - fx) * (1 - fy);
      h.mass[bx1 * bins + by] += w * fx * (1 - fy);
      h.mass[bx * bins + by1] += w * (1 - fx) * fy;
      h.mass[bx1 * bins + by1] += w * fx * fy;
    } else {
      auto bin = [&](float v) {
        return std::min(bins - 1, std::size_t(std::max(0.0f, (v + 1.0f) * 0.5f) * float(bins)));
      };
      h.mass[bin(n.x()) * bins + bin(n.y())] += w;
    }
    total += w;
    ++h.count;
  }
  if (total > 0.0)
    for (double& m : h.mass) m /= total;  // Eq. 7
  return h;
}

/// Histogram intersection S(A, B) = sum min(A_ij, B_ij), in [0, 1] (Eq. 8); 0 when either is empty.
/// @throws c2f::invalid_argument when the bin counts differ
inline double histogram_intersection(const NormalHistogram& a, const NormalHistogram& b) {
  detail::require(a.bins == b.bins, "histogram_intersection: ", a.bins, " bins against ", b.bins);
  if (a.count == 0 || b.count == 0) return 0.0;
  double s = 0.0;
  for (std::size_t i = 0; i < a.mass.size(); ++i) s += std::min(a.mass[i], b.mass[i]);
  return std::min(1.0, s);
}

/// Parameters of verify_pose().
struct VerificationParams {
  std::size_t bins = 20;           ///< histogram bins per axis (the paper: 20)
  bool soft_binning = true;        ///< bilinear votes (see normal_histogram); false = the paper's hard bins
  float inlier_distance = 0.005f;  ///< a point is explained when the other cloud has a point this close [m]
  /// Count only model points whose normal faces the camera (needs outward model normals) ...
  bool visible_only = true;
  /// ... at a cosine above this between normal and view ray: depth sensors lose grazing surfaces, in [0, 1)
  float min_view_cosine = 0.1f;
  /// Histogram A takes the visible model points that have a segment point this close [m]: parts hidden by
  /// other objects are left out, so occlusion does not lower S(A, B); 0 takes every visible point (the paper).
  float support_distance = 0.01f;
  Eigen::Vector3f viewpoint = Eigen::Vector3f::Zero();  ///< camera centre in the scene frame [m]
};

/// How well a posed model explains a scene segment.
struct VerificationResult {
  double histogram_intersection = 0.0;   ///< S(A, B) of Eq. 8 between visible (supported) model and segment normals
  double scene_inlier_ratio = 0.0;       ///< segment points with a posed model point within inlier_distance, [0, 1]
  double model_inlier_ratio = 0.0;       ///< visible model points with a segment point within inlier_distance, [0, 1]
  std::size_t visible_model_points = 0;  ///< model points facing the camera (above min_view_cosine)
  /// histogram_intersection * scene_inlier_ratio, in [0, 1], comparable across objects: 1 when the segment
  /// is explained completely by the posed model with matching normals.
  double score = 0.0;
};

namespace detail {
inline void check_verify_inputs(std::size_t model_size, bool model_normals, std::size_t segment_size,
                                bool segment_normals, const Eigen::Matrix4f& T_scene_model,
                                const VerificationParams& params) {
  const char* fn = "verify_pose: ";
  require(model_size > 0 && model_normals, fn, "the model needs points with normals");
  require(segment_size > 0 && segment_normals, fn, "the segment needs points with normals");
  require(T_scene_model.allFinite(), fn, "T_scene_model is NaN or infinite");
  require(params.inlier_distance > 0.0f, fn, "inlier_distance must be > 0 [m]");
  require(params.min_view_cosine >= 0.0f && params.min_view_cosine < 1.0f, fn, "min_view_cosine must be in [0, 1)");
}

/// Whether a posed model point p with normal n faces the camera (always, without VerificationParams::visible_only).
inline bool faces_camera(const Eigen::Vector3f& p, const Eigen::Vector3f& n, const VerificationParams& params) {
  return !params.visible_only || n.dot(params.viewpoint - p) > params.min_view_cosine * (params.viewpoint - p).norm();
}

/// The posed model points facing the camera (VerificationParams::visible_only) and their normals, scene frame.
struct VisibleModel {
  Eigen::Matrix3Xf points, normals;
};
template <class ModelIndex>
VisibleModel visible_model(const IndexedCloud<ModelIndex>& model, const Eigen::Matrix4f& T_scene_model,
                           const VerificationParams& params) {
  const Eigen::Matrix3Xf P = transform_points(T_scene_model, model.points());
  const Eigen::Matrix3Xf N = transform_normals(T_scene_model, model.normals());
  std::vector<Eigen::Index> visible;
  for (Eigen::Index i = 0; i < P.cols(); ++i)
    if (faces_camera(P.col(i), N.col(i), params)) visible.push_back(i);
  VisibleModel v{Eigen::Matrix3Xf(3, Eigen::Index(visible.size())), Eigen::Matrix3Xf(3, Eigen::Index(visible.size()))};
  for (std::size_t k = 0; k < visible.size(); ++k) {
    v.points.col(Eigen::Index(k)) = P.col(visible[k]);
    v.normals.col(Eigen::Index(k)) = N.col(visible[k]);
  }
  return v;
}

/// Whether any posed model point faces the camera: visible_model's points are not empty (without making them).
template <class ModelIndex>
bool any_visible(const IndexedCloud<ModelIndex>& model, const Eigen::Matrix4f& T_scene_model,
                 const VerificationParams& params) {
  if (!params.visible_only) return model.size() > 0;
  const Eigen::Matrix3f R = T_scene_model.topLeftCorner<3, 3>();
  const Eigen::Vector3f t = T_scene_model.topRightCorner<3, 1>();
  for (Eigen::Index i = 0; i < model.points().cols(); ++i)
    if (faces_camera(R * model.points().col(i) + t, R * model.normals().col(i), params)) return true;
  return false;
}

/// Of the visible model points, those with a segment point within inlier_distance (`explained`) and those with
/// one within support_distance (`supported`, every point when that is 0).
struct ModelSupport {
  std::size_t explained = 0, num_supported = 0;
  std::vector<char> supported;
};
template <class SegmentIndex>
ModelSupport model_support(const Eigen::Matrix3Xf& VP, const IndexedCloud<SegmentIndex>& segment,
                           const VerificationParams& params) {
  const float max_sq = params.inlier_distance * params.inlier_distance;
  const bool by_distance = params.support_distance > 0.0f;
  const float support_sq = params.support_distance * params.support_distance;
  ModelSupport m;
  m.supported.assign(std::size_t(VP.cols()), by_distance ? 0 : 1);
  m.num_supported = by_distance ? 0 : std::size_t(VP.cols());
  // both counts need a neighbour within the larger distance only: the bounded search skips the rest early
  const float bound_sq = std::max(max_sq, by_distance ? support_sq : 0.0f);
  std::size_t idx = 0;
  float sq = 0.0f;
  for (Eigen::Index k = 0; k < VP.cols(); ++k) {
    if (traits::nearest_within(segment.index(), VP.col(k).data(), bound_sq, &idx, &sq) == 0) continue;
    if (sq < max_sq) ++m.explained;
    if (by_distance && sq < support_sq) {
      m.supported[std::size_t(k)] = 1;
      ++m.num_supported;
    }
  }
  return m;
}

/// The share of segment points with a posed model point within inlier_distance. With `nearest`, also the model
/// point nearest to every `step`-th segment point (0, step, 2 step, ...; step >= 1) within that distance,
/// invalid_index where none is: what the colour agreement of the same pose pairs (colour_correlation), from the same
/// searches (up to rounding: these points are moved by one matrix product, colour_correlation's one by one).
template <class ModelIndex, class SegmentIndex>
double scene_inlier_ratio(const IndexedCloud<ModelIndex>& model, const IndexedCloud<SegmentIndex>& segment,
                          const Eigen::Matrix4f& T_scene_model, const VerificationParams& params,
                          std::vector<std::size_t>* nearest = nullptr, std::size_t step = 1) {
  const float max_sq = params.inlier_distance * params.inlier_distance;
  const Eigen::Matrix3Xf S = transform_points(inverse_pose(T_scene_model), segment.points());
  step = std::max<std::size_t>(1, step);
  if (nearest) nearest->assign((std::size_t(S.cols()) + step - 1) / step, invalid_index);
  std::size_t idx = 0, explained = 0;
  float sq = 0.0f;
  for (Eigen::Index k = 0; k < S.cols(); ++k) {
    if (traits::nearest_within(model.index(), S.col(k).data(), max_sq, &idx, &sq) == 0) continue;
    ++explained;
    if (nearest && std::size_t(k) % step == 0) (*nearest)[std::size_t(k) / step] = idx;
  }
  return double(explained) / double(S.cols());
}

/// The verifier's model inlier ratio alone: the share of visible posed model points with a segment point within
/// inlier_distance (0 when none is visible), without the histograms and the segment side's searches.
template <class SegmentIndex>
double model_inlier_ratio(const VisibleModel& v, const IndexedCloud<SegmentIndex>& segment,
                          const VerificationParams& params) {
  if (v.points.cols() == 0) return 0.0;
  return double(model_support(v.points, segment, params).explained) / double(v.points.cols());
}
template <class ModelIndex, class SegmentIndex>
double model_inlier_ratio(const IndexedCloud<ModelIndex>& model, const IndexedCloud<SegmentIndex>& segment,
                          const Eigen::Matrix4f& T_scene_model, const VerificationParams& params) {
  check_verify_inputs(model.size(), model.has_normals(), segment.size(), segment.has_normals(), T_scene_model, params);
  return model_inlier_ratio(visible_model(model, T_scene_model, params), segment, params);
}

/// S(A, B) of the verifier: the visible model points with support, each weighted by the cosine of its view angle
/// (a depth camera samples the image, so a surface at a grazing angle gives fewer points than its area; the
/// segment's points are such samples), against the segment's normals.
template <class SegmentIndex>
double supported_intersection(const VisibleModel& v, const ModelSupport& m, const IndexedCloud<SegmentIndex>& segment,
                              const VerificationParams& params) {
  Eigen::Matrix3Xf AP(3, Eigen::Index(m.num_supported)), AN(3, Eigen::Index(m.num_supported));
  std::vector<float> aw(m.num_supported);
  for (Eigen::Index k = 0, j = 0; k < v.points.cols(); ++k)
    if (m.supported[std::size_t(k)]) {
      AP.col(j) = v.points.col(k);
      AN.col(j) = v.normals.col(k);
      const Eigen::Vector3f ray = params.viewpoint - v.points.col(k);
      aw[std::size_t(j++)] = std::abs(v.normals.col(k).normalized().dot(ray)) / std::max(1e-9f, ray.norm());
    }
  const NormalHistogram a = normal_histogram(AN, params.bins, &AP, params.viewpoint, &aw, params.soft_binning);
  const NormalHistogram b = normal_histogram(segment.normals(), params.bins, &segment.points(), params.viewpoint,
                                             nullptr, params.soft_binning);
  return histogram_intersection(a, b);
}
}  // namespace detail

/// Scores the pose T_scene_model of `model` (model frame, with normals) against `segment` (scene frame,
/// with normals).
/// @throws c2f::invalid_argument when either cloud is empty or has no normals, or the pose is not finite
template <class ModelIndex, class SegmentIndex>
[[nodiscard]] VerificationResult verify_pose(const IndexedCloud<ModelIndex>& model,
                                             const IndexedCloud<SegmentIndex>& segment,
                                             const Eigen::Matrix4f& T_scene_model,
                                             const VerificationParams& params = {}) {
  detail::check_verify_inputs(model.size(), model.has_normals(), segment.size(), segment.has_normals(), T_scene_model,
                              params);
  VerificationResult r;
  const detail::VisibleModel v = detail::visible_model(model, T_scene_model, params);
  r.visible_model_points = std::size_t(v.points.cols());
  if (v.points.cols() == 0) return r;
  const detail::ModelSupport m = detail::model_support(v.points, segment, params);
  r.model_inlier_ratio = double(m.explained) / double(v.points.cols());
  r.histogram_intersection = detail::supported_intersection(v, m, segment, params);
  r.scene_inlier_ratio = detail::scene_inlier_ratio(model, segment, T_scene_model, params);
  r.score = r.histogram_intersection * r.scene_inlier_ratio;
  return r;
}

}  // namespace c2f
