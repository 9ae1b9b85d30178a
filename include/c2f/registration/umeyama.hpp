#pragma once
/// @file
/// Least-squares rigid transform between point pairs: S. Umeyama, "Least-squares estimation of
/// transformation parameters between two point patterns", IEEE TPAMI 13(4), 1991.
/// Weighted, without scale, reflection-safe (the sign correction S of Eq. (39)-(40)).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>
#include <cstddef>

#include "c2f/core/error.hpp"

namespace c2f {

/// Parameters of umeyama().
struct UmeyamaParams {
  /// The pairs are degenerate (collinear, or all at one point) when the second singular value of the
  /// cross-covariance is below this fraction of the first: the rotation about the line is undetermined.
  double degenerate_ratio = 1e-6;
};

/// Result of umeyama().
struct UmeyamaResult {
  Eigen::Matrix4f T_target_source = Eigen::Matrix4f::Identity();  ///< maps source points onto target points
  bool valid = false;  ///< false when the pairs are degenerate (then T_target_source is the identity)
  double rmse = 0.0;   ///< weighted RMS of |T source_i - target_i| over the pairs [m]
};

namespace detail {

/// Umeyama over n pairs given by get(i, x, y, w) (source x, target y, weight w >= 0).
template <class GetPair>
UmeyamaResult umeyama_pairs(std::size_t n, GetPair&& get, const UmeyamaParams& params) {
  UmeyamaResult result;
  if (n < 3) return result;
  double wsum = 0.0;
  Eigen::Vector3d mx = Eigen::Vector3d::Zero(), my = Eigen::Vector3d::Zero();
  Eigen::Vector3d x, y;
  double w = 1.0;
  for (std::size_t i = 0; i < n; ++i) {
    get(i, x, y, w);
    wsum += w;
    mx += w * x;
    my += w * y;
  }
  if (!(wsum > 0.0)) return result;
  mx /= wsum;
  my /= wsum;
  Eigen::Matrix3d sigma = Eigen::Matrix3d::Zero();  // Eq. (38): cross-covariance of target and source
  for (std::size_t i = 0; i < n; ++i) {
    get(i, x, y, w);
    sigma.noalias() += w * (y - my) * (x - mx).transpose();
  }
  sigma /= wsum;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sigma, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d d = svd.singularValues();
  if (!(d(0) > 0.0) || d(1) <= params.degenerate_ratio * d(0) || !std::isfinite(d(0))) return result;
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();  // Eq. (39)-(40): no reflection
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) S(2, 2) = -1.0;
  const Eigen::Matrix3d R = svd.matrixU() * S * svd.matrixV().transpose();
  const Eigen::Vector3d t = my - R * mx;  // Eq. (41), scale c = 1
  double sq = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    get(i, x, y, w);
    sq += w * (R * x + t - y).squaredNorm();
  }
  result.T_target_source.topLeftCorner<3, 3>() = R.cast<float>();
  result.T_target_source.topRightCorner<3, 1>() = t.cast<float>();
  result.valid = true;
  result.rmse = std::sqrt(sq / wsum);
  return result;
}

}  // namespace detail

/// The rigid transform T (rotation, translation) minimising sum_i w_i |T source_i - target_i|^2.
/// @param source  3 x N points
/// @param target  3 x N points, pair i is (source.col(i), target.col(i))
/// @param weights N weights >= 0, or empty for equal weights
/// @return the transform; `valid == false` when the pairs are degenerate (collinear, coincident)
/// @throws c2f::invalid_argument when N < 3, the sizes differ, a value is NaN/inf or a weight is negative
[[nodiscard]] inline UmeyamaResult umeyama(const Eigen::Matrix3Xf& source, const Eigen::Matrix3Xf& target,
                                           const Eigen::VectorXf& weights = Eigen::VectorXf(),
                                           const UmeyamaParams& params = {}) {
  const char* fn = "umeyama: ";
  detail::require(source.cols() == target.cols(), fn, "source has ", source.cols(), " points but target has ",
                  target.cols());
  detail::require(source.cols() >= 3, fn, "needs at least 3 point pairs, got ", source.cols());
  detail::require(weights.size() == 0 || weights.size() == source.cols(), fn, "weights has ", weights.size(),
                  " entries but there are ", source.cols(), " pairs");
  detail::require(source.allFinite() && target.allFinite(), fn, "a point is NaN or infinite");
  detail::require(weights.size() == 0 || (weights.allFinite() && (weights.array() >= 0.0f).all()), fn,
                  "weights must be finite and >= 0");
  return detail::umeyama_pairs(
      std::size_t(source.cols()),
      [&](std::size_t i, Eigen::Vector3d& x, Eigen::Vector3d& y, double& w) {
        x = source.col(Eigen::Index(i)).cast<double>();
        y = target.col(Eigen::Index(i)).cast<double>();
        w = weights.size() ? double(weights(Eigen::Index(i))) : 1.0;
      },
      params);
}

}  // namespace c2f
