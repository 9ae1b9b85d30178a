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
  /// > 0: ICP pairs an even subsample of at most this many source points (every ceil(N / max)-th, in order), and
  /// the result's inlier ratio counts them; 0: every point. Fewer searches per iteration for a pose that a few
  /// hundred well-spread points fix as well as thousands.
  std::size_t max_source_points = 0;
  /// > 0: ICP first converges on an even subsample of at most this many source points (of those max_source_points
  /// leaves), then goes on from that pose on all of them until it settles again: most iterations search few
  /// points, the last ones every point, so the pose is the full ICP's up to its tolerances. max_iterations bounds
  /// both phases together, except that the second gets at least 2 (so up to max_iterations + 2). 0: one phase.
  std::size_t coarse_source_points = 0;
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

namespace detail {

inline void check_icp_inputs(const Eigen::Matrix3Xf& source, std::size_t target_size, bool target_normals,
                             const Eigen::Matrix4f& T_init, const IcpParams& params, const IcpAnchors* anchors) {
  const char* fn = "icp: ";
  if (anchors) {
    require(anchors->source.cols() == anchors->target.cols(), fn, "anchors have ", anchors->source.cols(),
            " source but ", anchors->target.cols(), " target points");
    require(anchors->source.allFinite() && anchors->target.allFinite(), fn, "an anchor is NaN or infinite");
    require(anchors->weight >= 0.0 && std::isfinite(anchors->weight), fn, "anchor weight must be >= 0");
  }
  require(source.cols() > 0, fn, "the source has no points");
  require(target_size > 0, fn, "the target has no points");
  require(source.allFinite(), fn, "a source point is NaN or infinite");
  require(T_init.allFinite(), fn, "T_init is NaN or infinite");
  require(params.method == IcpMethod::point_to_point || target_normals, fn, "point_to_plane needs target normals");
  require(params.max_correspondence_distance > 0.0f, fn, "max_correspondence_distance must be > 0 [m]");
  require(params.trim_ratio > 0.0 && params.trim_ratio <= 1.0, fn, "trim_ratio must be in (0, 1], got ",
          params.trim_ratio);
  require(params.min_inlier_ratio >= 0.0 && params.min_inlier_ratio <= 1.0, fn, "min_inlier_ratio must be in [0, 1]");
  require(params.degeneracy_ratio >= 0.0, fn, "degeneracy_ratio must be >= 0");
}

/// The association step both metrics share: every source point moved by T and its nearest target point within
/// the maximum distance (searched in parallel), then the pairs one step uses.
struct IcpPairs {
  Eigen::Matrix3Xf moved;         ///< the source moved by the current pose
  std::vector<std::size_t> nn;    ///< per source point: its nearest target point, or invalid_index
  std::vector<float> nn_sq;       ///< ... and the squared distance (inf: none within the maximum)
  std::vector<std::size_t> used;  ///< source points paired in this step: within the maximum, then trimmed

  /// A source point's search bound: the maximum, or just past its distance to the target point it was paired with
  /// in the step before (moved with the source), when that is nearer. The nearest target point is never farther
  /// than that one, so the tighter bound finds the same point while the search prunes more (the margin covers the
  /// search's own rounding of the same distance). That holds for an exact nearest_within (KdTreeIndex, or any
  /// index through knn_search); an approximate one may pair otherwise than with the full bound.
  float bound(std::size_t i, const Eigen::Matrix3Xf& target_points, float max_sq) const {
    if (!warm || nn[i] == invalid_index) return max_sq;
    const float sq = (moved.col(Eigen::Index(i)) - target_points.col(Eigen::Index(nn[i]))).squaredNorm();
    return std::min(max_sq, sq * (1.0f + 1e-5f) + 1e-12f);
  }

  template <class Index>
  void associate(const Eigen::Matrix3Xf& source, const IndexedCloud<Index>& target, const Eigen::Matrix4f& T,
                 float max_sq, std::size_t threads) {
    const std::size_t n = std::size_t(source.cols());
    warm = warm && nn.size() == n;
    nn.resize(n), nn_sq.resize(n);
    moved = transform_points(T, source);
    constexpr std::size_t block = 256;
    parallel_for((n + block - 1) / block, threads, [&](std::size_t b) {
      for (std::size_t i = b * block; i < std::min(n, (b + 1) * block); ++i) {
        std::size_t idx = invalid_index;
        float sq = std::numeric_limits<float>::infinity();
        // only pairs within max_correspondence_distance are used: the bounded search skips the rest early
        const float b_sq = bound(i, target.points(), max_sq);
        if (traits::nearest_within(target.index(), moved.col(Eigen::Index(i)).data(), b_sq, &idx, &sq) == 0) {
          idx = invalid_index;
          sq = std::numeric_limits<float>::infinity();
        }
        nn[i] = idx;
        nn_sq[i] = sq;
      }
    });
    warm = true;
  }
  bool warm = false;  ///< nn holds the pairs of the step before
  /// The pairs within the maximum distance, then the closest trim_ratio of them (ties by index).
  void select(float max_sq, double trim_ratio) {
    used.clear();
    for (std::size_t i = 0; i < nn_sq.size(); ++i)
      if (nn_sq[i] < max_sq) used.push_back(i);
    if (trim_ratio < 1.0 && !used.empty()) {
      const std::size_t keep = std::max<std::size_t>(1, std::size_t(std::ceil(trim_ratio * double(used.size()))));
      std::nth_element(
          used.begin(), used.begin() + std::ptrdiff_t(keep - 1), used.end(),
          [&](std::size_t a, std::size_t b) { return nn_sq[a] < nn_sq[b] || (nn_sq[a] == nn_sq[b] && a < b); });
      used.resize(keep);
      std::sort(used.begin(), used.end());
    }
  }
  /// RMS distance of the used pairs [m].
  double used_rmse() const {
    double sq = 0.0;
    for (std::size_t i : used) sq += nn_sq[i];
    return std::sqrt(sq / double(used.size()));
  }
};

/// The anchors moved by the current pose, each weighing `weight` (all of them: IcpAnchors::weight times the pairs).
struct IcpStepAnchors {
  const IcpAnchors* anchors = nullptr;
  Eigen::Matrix3Xf moved;
  double weight = 0.0;
  std::size_t size() const { return anchors ? std::size_t(anchors->source.cols()) : 0; }
};

/// Point-to-point step (Umeyama over the pairs and the anchors); false when it has no solution.
template <class Index>
bool icp_point_to_point_step(const IcpPairs& s, const IndexedCloud<Index>& target, const IcpStepAnchors& a,
                             Eigen::Matrix4f& step) {
  const std::size_t np = s.used.size();
  const UmeyamaResult u = umeyama_pairs(
      np + a.size(),
      [&](std::size_t k, Eigen::Vector3d& x, Eigen::Vector3d& y, double& w) {
        if (k < np) {
          x = s.moved.col(Eigen::Index(s.used[k])).cast<double>();
          y = target.points().col(Eigen::Index(s.nn[s.used[k]])).template cast<double>();
          w = 1.0;
        } else {
          x = a.moved.col(Eigen::Index(k - np)).cast<double>();
          y = a.anchors->target.col(Eigen::Index(k - np)).cast<double>();
          w = a.weight;
        }
      },
      UmeyamaParams{});
  if (!u.valid) return false;
  step = u.T_target_source;
  return true;
}

/// Point-to-plane step; false when the system has no finite solution.
/// Linearised about the pairs' centroid c, rotation scaled by their RMS radius L so that rotation and translation
/// compare: rows [((p - c) x n) / L, n] . [L omega; t] = (q - p) . n (Low 2004). Directions the target does not
/// constrain (a cylinder's axis, a plane's in-plane motion) have tiny eigenvalues; the step leaves them alone
/// instead of sliding along noise (degeneracy-aware solution, Zhang et al., ICRA 2016).
template <class Index>
bool icp_point_to_plane_step(const IcpPairs& s, const IndexedCloud<Index>& target, const IcpStepAnchors& a,
                             double degeneracy_ratio, Eigen::Matrix4f& step) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (std::size_t i : s.used) c += s.moved.col(Eigen::Index(i)).cast<double>();
  c /= double(s.used.size());
  double L2 = 0.0;
  for (std::size_t i : s.used) L2 += (s.moved.col(Eigen::Index(i)).cast<double>() - c).squaredNorm();
  const double L = std::max(1e-6, std::sqrt(L2 / double(s.used.size())));
  Eigen::Matrix<double, 6, 6> AtA = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> Atb = Eigen::Matrix<double, 6, 1>::Zero();
  for (std::size_t i : s.used) {
    const Eigen::Vector3d p = s.moved.col(Eigen::Index(i)).cast<double>();
    const Eigen::Vector3d q = target.points().col(Eigen::Index(s.nn[i])).template cast<double>();
    const Eigen::Vector3d nq = target.normals().col(Eigen::Index(s.nn[i])).template cast<double>();
    Eigen::Matrix<double, 6, 1> row;
    row << (p - c).cross(nq) / L, nq;
    AtA.noalias() += row * row.transpose();
    Atb.noalias() += row * (q - p).dot(nq);
  }
  for (std::size_t k = 0; k < a.size(); ++k) {  // three rows each: q - p = omega x (p - c) + t
    const Eigen::Vector3d p = a.moved.col(Eigen::Index(k)).cast<double>();
    const Eigen::Vector3d q = a.anchors->target.col(Eigen::Index(k)).cast<double>();
    Eigen::Matrix<double, 3, 6> J;
    const Eigen::Vector3d d = (p - c) / L;
    J << 0, d.z(), -d.y(), 1, 0, 0,  //
        -d.z(), 0, d.x(), 0, 1, 0,   //
        d.y(), -d.x(), 0, 0, 0, 1;
    AtA.noalias() += a.weight * J.transpose() * J;
    Atb.noalias() += a.weight * J.transpose() * (q - p);
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(AtA);
  if (eig.info() != Eigen::Success) return false;
  const Eigen::Matrix<double, 6, 1> ev = eig.eigenvalues();  // ascending
  const Eigen::Matrix<double, 6, 6> V = eig.eigenvectors();
  Eigen::Matrix<double, 6, 1> x = Eigen::Matrix<double, 6, 1>::Zero();
  for (int k = 0; k < 6; ++k)
    if (ev(k) > degeneracy_ratio * ev(5) && ev(k) > 0.0) x += V.col(k) * (V.col(k).dot(Atb) / ev(k));
  if (!x.allFinite()) return false;
  const Eigen::Vector3d w = x.head<3>() / L;
  const double angle = w.norm();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (angle > 0.0) R = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
  step = Eigen::Matrix4f::Identity();
  step.topLeftCorner<3, 3>() = R.cast<float>();
  step.topRightCorner<3, 1>() = (c - R * c + x.tail<3>()).cast<float>();
  return true;
}

/// When the pairs' error has settled: it changed by less than rmse_epsilon of itself, or has not improved on its
/// best for three iterations. The steps may never vanish while the error no longer moves: sliding along a
/// direction the surface leaves loose, or pairs that flip between two neighbours.
struct IcpSettling {
  double prev = -1.0, best = -1.0;
  std::size_t stalled = 0;
  bool settled(double rmse, double epsilon) {
    if (prev >= 0.0 && std::abs(prev - rmse) <= epsilon * rmse) return true;
    if (best < 0.0 || rmse < best * (1.0 - epsilon)) {
      best = rmse;
      stalled = 0;
    } else if (++stalled >= 3) {
      return true;
    }
    prev = rmse;
    return false;
  }
};

}  // namespace detail

/// Refines `T_init` so that T source lies on the target.
/// @param all_source 3 x N points [m] in the source frame (a subsample of them with IcpParams::max_source_points;
///        a smaller one first with IcpParams::coarse_source_points)
/// @param target the target points, index and normals (point_to_plane needs them)
/// @param T_init initial T_target_source
/// @param anchors optional fixed pairs (see IcpAnchors)
/// @return the pose and its statistics; `converged == false` when the steps did not settle within
///         max_iterations, or too few source points found a target point (no overlap)
/// @throws c2f::invalid_argument on an empty source or target, NaN/inf points, point_to_plane without
///         normals, or parameters out of range
template <class Index>
[[nodiscard]] IcpResult icp(const Eigen::Matrix3Xf& all_source, const IndexedCloud<Index>& target,
                            const Eigen::Matrix4f& T_init = Eigen::Matrix4f::Identity(), const IcpParams& params = {},
                            const IcpAnchors* anchors = nullptr) {
  detail::check_icp_inputs(all_source, target.size(), target.has_normals(), T_init, params, anchors);
  const Eigen::Index stride =
      params.max_source_points > 0 && std::size_t(all_source.cols()) > params.max_source_points
          ? (all_source.cols() + Eigen::Index(params.max_source_points) - 1) / Eigen::Index(params.max_source_points)
          : 1;
  Eigen::Matrix3Xf subsample;
  if (stride > 1) {
    subsample.resize(3, (all_source.cols() + stride - 1) / stride);
    for (Eigen::Index i = 0; i < subsample.cols(); ++i) subsample.col(i) = all_source.col(i * stride);
  }
  const Eigen::Matrix3Xf& source = stride > 1 ? subsample : all_source;
  const std::size_t n = std::size_t(source.cols());
  const float max_sq = params.max_correspondence_distance * params.max_correspondence_distance;
  const std::size_t min_pairs = std::max<std::size_t>(3, params.min_correspondences);
  detail::IcpPairs s;
  detail::IcpStepAnchors a;
  a.anchors = anchors;
  detail::IcpSettling settling;
  Eigen::Matrix4f T = T_init;
  bool settled = false;
  std::size_t it = 0, max_it = params.max_iterations;
  if (params.coarse_source_points > 0 && n > 2 * params.coarse_source_points) {
    IcpParams coarse = params;  // the first phase: a subsample of `source`, from T_init
    coarse.max_source_points = params.coarse_source_points;
    coarse.coarse_source_points = 0;
    const IcpResult c = icp(source, target, T_init, coarse, anchors);
    T = c.T_target_source;
    it = c.iterations;
    max_it = std::max(params.max_iterations, it + 2);
  }
  for (; it < max_it; ++it) {
    s.associate(source, target, T, max_sq, params.num_threads);
    s.select(max_sq, params.trim_ratio);
    if (s.used.size() < min_pairs) break;
    if (settling.settled(s.used_rmse(), params.rmse_epsilon)) {
      settled = true;
      break;
    }
    // each anchor weighs a.weight, so that all anchors weigh `weight` times all nearest-neighbour pairs
    a.weight = a.size() ? anchors->weight * double(s.used.size()) / double(a.size()) : 0.0;
    if (a.size()) a.moved = transform_points(T, anchors->source);
    Eigen::Matrix4f step = Eigen::Matrix4f::Identity();
    const bool solved = params.method == IcpMethod::point_to_point
                            ? detail::icp_point_to_point_step(s, target, a, step)
                            : detail::icp_point_to_plane_step(s, target, a, params.degeneracy_ratio, step);
    if (!solved) break;
    T = orthonormalize_pose(step * T);
    const double dt = step.topRightCorner<3, 1>().cast<double>().norm();  // includes the motion of c
    const double dr = pose_error(step, Eigen::Matrix4f::Identity()).rotation;
    if (dt < params.translation_epsilon && dr < params.rotation_epsilon) {
      settled = true;
      ++it;
      break;
    }
  }
  s.associate(source, target, T, max_sq, params.num_threads);
  double sq = 0.0;
  std::size_t inl = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (s.nn_sq[i] < max_sq) {
      sq += s.nn_sq[i];
      ++inl;
    }
  IcpResult result;
  result.T_target_source = T;
  result.iterations = it;
  result.num_inliers = inl;
  result.inlier_ratio = double(inl) / double(n);
  result.rmse = inl ? std::sqrt(sq / double(inl)) : 0.0;
  result.converged = settled && inl >= min_pairs && result.inlier_ratio >= params.min_inlier_ratio;
  return result;
}

}  // namespace c2f
