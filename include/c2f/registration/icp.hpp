#pragma once
/// @file
/// Iterative Closest Point: point-to-point (Besl & McKay 1992, Umeyama per step) and point-to-plane
/// (Chen & Medioni 1992, linearised 6x6 least squares), with distance rejection and trimming, over a
/// 3-D index of the target (the object model). Thread count never changes the result: neighbour
/// searches run in parallel, every sum runs in one fixed order.

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <numeric>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/pose.hpp"
#include "c2f/core/types.hpp"
#include "c2f/registration/umeyama.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/indexed_cloud.hpp"
#include "c2f/search/kdtree_index.hpp"

namespace c2f {

/// The error ICP minimises.
enum class IcpMethod {
  point_to_point,  ///< sum |T p - q|^2
  point_to_plane,  ///< sum ((T p - q) . n_q)^2, needs target normals; converges faster on smooth surfaces
};

/// Parameters of icp().
struct IcpParams {
  IcpMethod method = IcpMethod::point_to_plane;  ///< error metric
  std::size_t max_iterations = 50;               ///< iterations at most
  float max_correspondence_distance = 0.01f;     ///< pairs farther apart are rejected [m]
  double trim_ratio = 1.0;                       ///< keep this fraction of the closest pairs per iteration, in (0, 1]
  double translation_epsilon = 1e-5;             ///< converged when a step moves less than this [m] ...
  double rotation_epsilon = 1e-5;                ///< ... and rotates less than this [rad], ...
  double rmse_epsilon = 1e-5;           ///< ... or the pairs' RMS distance changes by less than this share of itself
  double min_inlier_ratio = 0.3;        ///< converged also needs this share of source points paired, in [0, 1]
  std::size_t min_correspondences = 6;  ///< fewer pairs than this stops ICP unconverged
  /// point_to_plane leaves a direction alone when its eigenvalue is below this share of the largest
  /// (rotation scaled by the points' RMS radius): the target does not constrain it (a cylinder's axis,
  /// a plane's in-plane motion), so the initial pose stands there instead of sliding along noise, >= 0
  double degeneracy_ratio = 1e-3;
  std::size_t num_threads = 0;  ///< threads for the neighbour searches (0 = all cores)
};

/// Result of icp().
struct IcpResult {
  Eigen::Matrix4f T_target_source = Eigen::Matrix4f::Identity();  ///< refined pose
  bool converged = false;       ///< steps became small within max_iterations and enough points paired
  std::size_t iterations = 0;   ///< iterations run
  double rmse = 0.0;            ///< RMS distance of the final pairs [m]
  double inlier_ratio = 0.0;    ///< source points with a target point within max_correspondence_distance
  std::size_t num_inliers = 0;  ///< number of those points
};

/// Fixed pairs that ICP keeps alongside its nearest-neighbour pairs: the keypoint correspondences of
/// RANSAC, say. They pin what the surface alone leaves loose (a cylinder's rotation about its axis, a
/// face seen head-on) without pulling where the surface is clear.
struct IcpAnchors {
  Eigen::Matrix3Xf source;  ///< 3 x K points in the source frame [m]
  Eigen::Matrix3Xf target;  ///< 3 x K points in the target frame [m], pair i is column i of both
  double weight = 0.1;      ///< their total weight as a share of the nearest-neighbour pairs' total, >= 0
};

/// Refines `T_init` so that T source lies on the target.
/// @param source 3 x N points [m] in the source frame
/// @param target the target points, index and normals (point_to_plane needs them)
/// @param T_init initial T_target_source
/// @param anchors optional fixed pairs (see IcpAnchors)
/// @return the pose and its statistics; `converged == false` when the steps did not settle within
///         max_iterations, or too few source points found a target point (no overlap)
/// @throws c2f::invalid_argument on an empty source or target, NaN/inf points, point_to_plane without
///         normals, or parameters out of range
template <class Index>
[[nodiscard]] IcpResult icp(const Eigen::Matrix3Xf& source, const IndexedCloud<Index>& target,
                            const Eigen::Matrix4f& T_init = Eigen::Matrix4f::Identity(), const IcpParams& params = {},
                            const IcpAnchors* anchors = nullptr) {
  const char* fn = "icp: ";
  if (anchors) {
    detail::require(anchors->source.cols() == anchors->target.cols(), fn, "anchors have ", anchors->source.cols(),
                    " source but ", anchors->target.cols(), " target points");
    detail::require(anchors->source.allFinite() && anchors->target.allFinite(), fn, "an anchor is NaN or infinite");
    detail::require(anchors->weight >= 0.0 && std::isfinite(anchors->weight), fn, "anchor weight must be >= 0");
  }
  const std::size_t num_anchors = anchors ? std::size_t(anchors->source.cols()) : 0;
  detail::require(source.cols() > 0, fn, "the source has no points");
  detail::require(target.size() > 0, fn, "the target has no points");
  detail::require(source.allFinite(), fn, "a source point is NaN or infinite");
  detail::require(T_init.allFinite(), fn, "T_init is NaN or infinite");
  detail::require(params.method == IcpMethod::point_to_point || target.has_normals(), fn,
                  "point_to_plane needs target normals");
  detail::require(params.max_correspondence_distance > 0.0f, fn, "max_correspondence_distance must be > 0 [m]");
  detail::require(params.trim_ratio > 0.0 && params.trim_ratio <= 1.0, fn, "trim_ratio must be in (0, 1], got ",
                  params.trim_ratio);
  detail::require(params.min_inlier_ratio >= 0.0 && params.min_inlier_ratio <= 1.0, fn,
                  "min_inlier_ratio must be in [0, 1]");
  detail::require(params.degeneracy_ratio >= 0.0, fn, "degeneracy_ratio must be >= 0");

  const std::size_t n = std::size_t(source.cols());
  const float max_sq = params.max_correspondence_distance * params.max_correspondence_distance;
  std::vector<std::size_t> nn(n);
  std::vector<float> nn_sq(n);
  Eigen::Matrix3Xf moved(3, Eigen::Index(n)), moved_anchors;
  auto associate = [&](const Eigen::Matrix4f& T) {
    moved = transform_points(T, source);
    constexpr std::size_t block = 256;
    detail::parallel_for((n + block - 1) / block, params.num_threads, [&](std::size_t b) {
      for (std::size_t i = b * block; i < std::min(n, (b + 1) * block); ++i) {
        std::size_t idx = invalid_index;
        float sq = std::numeric_limits<float>::infinity();
        // only pairs within max_correspondence_distance are used: the bounded search skips the rest early
        if (traits::nearest_within(target.index(), moved.col(Eigen::Index(i)).data(), max_sq, &idx, &sq) == 0) {
          idx = invalid_index;
          sq = std::numeric_limits<float>::infinity();
        }
        nn[i] = idx;
        nn_sq[i] = sq;
      }
    });
  };
  // The pairs used in a step: within max distance, then the closest trim_ratio of them (ties by index).
  std::vector<std::size_t> pairs;
  auto select = [&] {
    pairs.clear();
    for (std::size_t i = 0; i < n; ++i)
      if (nn_sq[i] < max_sq) pairs.push_back(i);
    if (params.trim_ratio < 1.0 && !pairs.empty()) {
      const std::size_t keep =
          std::max<std::size_t>(1, std::size_t(std::ceil(params.trim_ratio * double(pairs.size()))));
      std::nth_element(
          pairs.begin(), pairs.begin() + std::ptrdiff_t(keep - 1), pairs.end(),
          [&](std::size_t a, std::size_t b) { return nn_sq[a] < nn_sq[b] || (nn_sq[a] == nn_sq[b] && a < b); });
      pairs.resize(keep);
      std::sort(pairs.begin(), pairs.end());
    }
  };

  IcpResult result;
  Eigen::Matrix4f T = T_init;
  bool settled = false;
  std::size_t it = 0;
  double prev_rmse = -1.0, best_rmse = -1.0;
  std::size_t stalled = 0;
  for (; it < params.max_iterations; ++it) {
    associate(T);
    select();
    if (pairs.size() < std::max<std::size_t>(3, params.min_correspondences)) break;
    double pair_sq = 0.0;
    for (std::size_t i : pairs) pair_sq += nn_sq[i];
    const double pair_rmse = std::sqrt(pair_sq / double(pairs.size()));
    // The steps may never vanish while the error no longer moves: sliding along a direction the surface
    // leaves loose, or pairs that flip between two neighbours. Settled when the error changed by less than
    // rmse_epsilon, or has not improved on its best for three iterations.
    if (prev_rmse >= 0.0 && std::abs(prev_rmse - pair_rmse) <= params.rmse_epsilon * pair_rmse) {
      settled = true;
      break;
    }
    if (best_rmse < 0.0 || pair_rmse < best_rmse * (1.0 - params.rmse_epsilon)) {
      best_rmse = pair_rmse;
      stalled = 0;
    } else if (++stalled >= 3) {
      settled = true;
      break;
    }
    prev_rmse = pair_rmse;
    Eigen::Matrix4f step = Eigen::Matrix4f::Identity();
    // each anchor weighs anchor_w, so that all anchors weigh `weight` times all nearest-neighbour pairs
    const double anchor_w = num_anchors ? anchors->weight * double(pairs.size()) / double(num_anchors) : 0.0;
    if (num_anchors) moved_anchors = transform_points(T, anchors->source);
    if (params.method == IcpMethod::point_to_point) {
      const UmeyamaResult u = detail::umeyama_pairs(
          pairs.size() + num_anchors,
          [&](std::size_t k, Eigen::Vector3d& x, Eigen::Vector3d& y, double& w) {
            if (k < pairs.size()) {
              x = moved.col(Eigen::Index(pairs[k])).cast<double>();
              y = target.points().col(Eigen::Index(nn[pairs[k]])).template cast<double>();
              w = 1.0;
            } else {
              x = moved_anchors.col(Eigen::Index(k - pairs.size())).cast<double>();
              y = anchors->target.col(Eigen::Index(k - pairs.size())).cast<double>();
              w = anchor_w;
            }
          },
          UmeyamaParams{});
      if (!u.valid) break;
      step = u.T_target_source;
    } else {
      // Linearised point-to-plane about the pairs' centroid c, rotation scaled by their RMS radius L so
      // that rotation and translation compare: rows [((p - c) x n) / L, n] . [L omega; t] = (q - p) . n
      // (Low 2004). Directions the target does not constrain (a cylinder's axis, a plane's in-plane
      // motion) have tiny eigenvalues; the step leaves them alone instead of sliding along noise
      // (degeneracy-aware solution, Zhang et al., ICRA 2016).
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (std::size_t i : pairs) c += moved.col(Eigen::Index(i)).cast<double>();
      c /= double(pairs.size());
      double L2 = 0.0;
      for (std::size_t i : pairs) L2 += (moved.col(Eigen::Index(i)).cast<double>() - c).squaredNorm();
      const double L = std::max(1e-6, std::sqrt(L2 / double(pairs.size())));
      Eigen::Matrix<double, 6, 6> AtA = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> Atb = Eigen::Matrix<double, 6, 1>::Zero();
      for (std::size_t i : pairs) {
        const Eigen::Vector3d p = moved.col(Eigen::Index(i)).cast<double>();
        const Eigen::Vector3d q = target.points().col(Eigen::Index(nn[i])).template cast<double>();
        const Eigen::Vector3d nq = target.normals().col(Eigen::Index(nn[i])).template cast<double>();
        Eigen::Matrix<double, 6, 1> a;
        a << (p - c).cross(nq) / L, nq;
        AtA.noalias() += a * a.transpose();
        Atb.noalias() += a * (q - p).dot(nq);
      }
      for (std::size_t k = 0; k < num_anchors; ++k) {  // three rows each: q - p = omega x (p - c) + t
        const Eigen::Vector3d p = moved_anchors.col(Eigen::Index(k)).cast<double>();
        const Eigen::Vector3d q = anchors->target.col(Eigen::Index(k)).cast<double>();
        Eigen::Matrix<double, 3, 6> J;
        const Eigen::Vector3d d = (p - c) / L;
        J << 0, d.z(), -d.y(), 1, 0, 0,  //
            -d.z(), 0, d.x(), 0, 1, 0,   //
            d.y(), -d.x(), 0, 0, 0, 1;
        AtA.noalias() += anchor_w * J.transpose() * J;
        Atb.noalias() += anchor_w * J.transpose() * (q - p);
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(AtA);
      if (eig.info() != Eigen::Success) break;
      const Eigen::Matrix<double, 6, 1> ev = eig.eigenvalues();  // ascending
      const Eigen::Matrix<double, 6, 6> V = eig.eigenvectors();
      Eigen::Matrix<double, 6, 1> x = Eigen::Matrix<double, 6, 1>::Zero();
      for (int k = 0; k < 6; ++k)
        if (ev(k) > params.degeneracy_ratio * ev(5) && ev(k) > 0.0) x += V.col(k) * (V.col(k).dot(Atb) / ev(k));
      if (!x.allFinite()) break;
      const Eigen::Vector3d w = x.head<3>() / L;
      const double angle = w.norm();
      Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
      if (angle > 0.0) R = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
      step.topLeftCorner<3, 3>() = R.cast<float>();
      step.topRightCorner<3, 1>() = (c - R * c + x.tail<3>()).cast<float>();
    }
    T = orthonormalize_pose(step * T);
    const double dt = step.topRightCorner<3, 1>().cast<double>().norm();  // includes the motion of c
    const double dr = pose_error(step, Eigen::Matrix4f::Identity()).rotation;
    if (dt < params.translation_epsilon && dr < params.rotation_epsilon) {
      settled = true;
      ++it;
      break;
    }
  }
  associate(T);
  double sq = 0.0;
  std::size_t inl = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (nn_sq[i] < max_sq) {
      sq += nn_sq[i];
      ++inl;
    }
  result.T_target_source = T;
  result.iterations = it;
  result.num_inliers = inl;
  result.inlier_ratio = double(inl) / double(n);
  result.rmse = inl ? std::sqrt(sq / double(inl)) : 0.0;
  result.converged = settled && inl >= std::max<std::size_t>(3, params.min_correspondences) &&
                     result.inlier_ratio >= params.min_inlier_ratio;
  return result;
}

}  // namespace c2f
