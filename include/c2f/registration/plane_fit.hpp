#pragma once
/// @file
/// RANSAC plane fit (three-point hypotheses, refit by least squares on the inliers): the support plane
/// of model building. Seeded, so the same input and seed give the same plane.

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "c2f/core/detail/random.hpp"
#include "c2f/core/error.hpp"

namespace c2f {

/// Parameters of fit_plane().
struct PlaneFitParams {
  float inlier_threshold = 0.01f;   ///< point-plane distance of an inlier [m]
  std::size_t iterations = 500;     ///< hypotheses drawn
  std::size_t max_samples = 20000;  ///< points scored per hypothesis (a fixed random subset when more)
  std::uint64_t seed = 42;
};

/// A plane n . x + d = 0 with unit n.
struct Plane {
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();
  float d = 0.0f;
  std::size_t inliers = 0;  ///< points within the threshold (of all points)
  bool found = false;
  float distance(const Eigen::Vector3f& p) const { return normal.dot(p) + d; }  ///< signed
};

/// The plane with the most inliers. Fewer than 3 points, or all collinear, give `found == false`.
/// @throws c2f::invalid_argument on NaN/inf points or parameters out of range
[[nodiscard]] inline Plane fit_plane(const Eigen::Matrix3Xf& points, const PlaneFitParams& params = {}) {
  detail::require(points.allFinite(), "fit_plane: a point is NaN or infinite");
  detail::require(params.inlier_threshold > 0 && params.iterations > 0 && params.max_samples >= 3,
                  "fit_plane: parameters out of range");
  Plane best;
  const std::size_t n = std::size_t(points.cols());
  if (n < 3) return best;
  detail::SplitMix64 rng(params.seed, 0x91a4e);
  std::vector<std::size_t> subset;
  if (n > params.max_samples)
    for (std::size_t k = 0; k < params.max_samples; ++k) subset.push_back(std::size_t(rng.next() % n));
  else
    for (std::size_t k = 0; k < n; ++k) subset.push_back(k);
  auto count = [&](const Eigen::Vector3f& nrm, float d) {
    std::size_t c = 0;
    for (std::size_t i : subset) c += std::abs(nrm.dot(points.col(Eigen::Index(i))) + d) < params.inlier_threshold;
    return c;
  };
  std::size_t best_count = 0;
  for (std::size_t it = 0; it < params.iterations; ++it) {
    const Eigen::Vector3f a = points.col(Eigen::Index(rng.next() % n)), b = points.col(Eigen::Index(rng.next() % n)),
                          c = points.col(Eigen::Index(rng.next() % n));
    Eigen::Vector3f nrm = (b - a).cross(c - a);
    const float len = nrm.norm();
    if (len < 1e-8f) continue;
    nrm /= len;
    const float d = -nrm.dot(a);
    const std::size_t k = count(nrm, d);
    if (k > best_count) best_count = k, best.normal = nrm, best.d = d, best.found = true;
  }
  if (!best.found) return best;
  for (int refit = 0; refit < 2; ++refit) {  // least squares on all inliers
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    std::size_t m = 0;
    for (std::size_t i = 0; i < n; ++i)
      if (std::abs(best.distance(points.col(Eigen::Index(i)))) < params.inlier_threshold)
        mean += points.col(Eigen::Index(i)).cast<double>(), ++m;
    if (m < 3) break;
    mean /= double(m);
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < n; ++i)
      if (std::abs(best.distance(points.col(Eigen::Index(i)))) < params.inlier_threshold) {
        const Eigen::Vector3d q = points.col(Eigen::Index(i)).cast<double>() - mean;
        cov += q * q.transpose();
      }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    Eigen::Vector3f nrm = es.eigenvectors().col(0).cast<float>();
    if (nrm.dot(best.normal) < 0) nrm = -nrm;
    best.normal = nrm;
    best.d = -nrm.dot(mean.cast<float>());
  }
  best.inliers = 0;
  for (std::size_t i = 0; i < n; ++i)
    best.inliers += std::abs(best.distance(points.col(Eigen::Index(i)))) < params.inlier_threshold;
  return best;
}

}  // namespace c2f
