#pragma once
// Exact point-to-mesh distance for tests that check rendered or built geometry against a mesh.
#include <Eigen/Core>
#include <algorithm>
#include <limits>

#include "examples/common/mesh.hpp"

namespace c2f::synth {

/// Distance of a point to a triangle (closest point by regions, Ericson, Real-Time Collision Detection 5.1.5).
inline float point_triangle(const Eigen::Vector3f& p, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                            const Eigen::Vector3f& c) {
  const Eigen::Vector3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return (p - a).norm();
  const Eigen::Vector3f bp = p - b;
  const float d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return (p - b).norm();
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + d1 / (d1 - d3) * ab)).norm();
  const Eigen::Vector3f cp = p - c;
  const float d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return (p - c).norm();
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + d2 / (d2 - d6) * ac)).norm();
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).norm();
  const float denom = 1 / (va + vb + vc);
  return (p - (a + ab * vb * denom + ac * vc * denom)).norm();
}

/// Exact distance to a mesh (every triangle tested).
struct MeshDistance {
  const Mesh& m;
  explicit MeshDistance(const Mesh& mesh) : m(mesh) {}
  float operator()(const Eigen::Vector3f& p) const {
    float best = std::numeric_limits<float>::infinity();
    for (const auto& f : m.faces)
      best = std::min(best, point_triangle(p, m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]));
    return best;
  }
};

}  // namespace c2f::synth
