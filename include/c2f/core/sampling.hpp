#pragma once
/// @file
/// Uniform keypoint sampling: one point per cube of a grid, the one nearest the cube's centre (as PCL's
/// UniformSampling), returned as indices so that normals and colours stay attached.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "c2f/core/error.hpp"

namespace c2f {

/// Indices of one point per radius-sized cube, ascending.
/// @param points 3 x N points [m] (non-finite points are skipped)
/// @param radius cube edge [m], > 0
/// @throws c2f::invalid_argument when radius is not > 0
inline std::vector<std::size_t> uniform_sample(const Eigen::Matrix3Xf& points, float radius) {
  detail::require(radius > 0.0f && std::isfinite(radius), "uniform_sample: radius must be > 0 [m], got ", radius);
  float extent = 0.0f;  // cells are keyed by 64-bit integer coordinates: p / radius must fit one
  for (Eigen::Index i = 0; i < points.cols(); ++i)
    if (points.col(i).allFinite()) extent = std::max(extent, points.col(i).cwiseAbs().maxCoeff());
  detail::require(double(extent) / double(radius) < 1e15, "uniform_sample: a radius of ", radius,
                  " is too small for points up to ", extent, " from the origin (over 1e15 cells per axis)");
  struct Best {
    std::size_t index;
    float sq;
  };
  std::unordered_map<std::uint64_t, Best> cells;
  auto key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return (std::uint64_t(x & 0x1FFFFF) << 42) | (std::uint64_t(y & 0x1FFFFF) << 21) | std::uint64_t(z & 0x1FFFFF);
  };
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Vector3f p = points.col(i);
    if (!p.allFinite()) continue;
    const Eigen::Vector3f g = p / radius;
    const std::int64_t x = std::int64_t(std::floor(g.x())), y = std::int64_t(std::floor(g.y())),
                       z = std::int64_t(std::floor(g.z()));
    const Eigen::Vector3f centre =
        (Eigen::Vector3f(float(x), float(y), float(z)) + Eigen::Vector3f::Constant(0.5f)) * radius;
    const float sq = (p - centre).squaredNorm();
    auto [it, inserted] = cells.try_emplace(key(x, y, z), Best{std::size_t(i), sq});
    if (!inserted && (sq < it->second.sq || (sq == it->second.sq && std::size_t(i) < it->second.index)))
      it->second = Best{std::size_t(i), sq};
  }
  std::vector<std::size_t> out;
  out.reserve(cells.size());
  for (const auto& c : cells) out.push_back(c.second.index);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace c2f
