#pragma once
/// @file
/// Pose-graph refinement: the global step of model building. Nodes are poses T_world_node; each edge
/// is a measured relative pose Z_ij ~ T_i^-1 T_j (frame-to-frame registration, a loop closure). All
/// poses are refined together by Gauss-Newton on the weighted squared edge errors
///   e_ij = [ t(E) / sigma_t ; log(R(E)) / sigma_r ],  E = Z_ij^-1 T_i^-1 T_j,
/// with the first node held fixed (it defines the world frame). Pure Eigen, double precision.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <vector>

#include "c2f/core/error.hpp"

namespace c2f {

/// One measured relative pose between nodes i and j: Z_ij = T_i^-1 T_j (node j in node i's frame).
struct PoseGraphEdge {
  std::size_t i = 0, j = 0;
  Eigen::Matrix4d Z_ij = Eigen::Matrix4d::Identity();
  double weight = 1.0;  ///< multiplies this edge's squared error, > 0 (e.g. its inlier share)
};

/// Parameters of optimize_pose_graph().
struct PoseGraphParams {
  double translation_sigma = 0.01;   ///< expected translation error of an edge [m]
  double rotation_sigma = 0.017453;  ///< expected rotation error of an edge [rad] (1 degree)
  std::size_t max_iterations = 30;   ///< Gauss-Newton iterations at most
  double step_epsilon = 1e-9;        ///< stop when the update's norm is below this
};

/// Result of optimize_pose_graph().
struct PoseGraphResult {
  std::vector<Eigen::Matrix4d> poses;  ///< refined T_world_node; poses[0] is the input's poses[0]
  double initial_cost = 0.0;           ///< weighted sum of squared normalised errors before ...
  double final_cost = 0.0;             ///< ... and after
  std::size_t iterations = 0;
};

namespace detail {
inline Eigen::Matrix3d so3_exp(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}
inline Eigen::Vector3d so3_log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}
inline Eigen::Matrix4d inverse_rigid(const Eigen::Matrix4d& T) {
  Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  I.topLeftCorner<3, 3>() = T.topLeftCorner<3, 3>().transpose();
  I.topRightCorner<3, 1>() = -I.topLeftCorner<3, 3>() * T.topRightCorner<3, 1>();
  return I;
}
// T * exp(delta), delta = [omega; v]: rotation about the node's own axes, translation in its frame
inline Eigen::Matrix4d perturb(const Eigen::Matrix4d& T, const Eigen::Matrix<double, 6, 1>& d) {
  Eigen::Matrix4d P = T;
  P.topLeftCorner<3, 3>() = T.topLeftCorner<3, 3>() * so3_exp(d.head<3>());
  P.topRightCorner<3, 1>() += T.topLeftCorner<3, 3>() * d.tail<3>();
  return P;
}
inline Eigen::Matrix<double, 6, 1> edge_error(const Eigen::Matrix4d& Ti, const Eigen::Matrix4d& Tj,
                                              const PoseGraphEdge& e, const PoseGraphParams& p) {
  const Eigen::Matrix4d E = inverse_rigid(e.Z_ij) * inverse_rigid(Ti) * Tj;
  Eigen::Matrix<double, 6, 1> r;
  r.head<3>() = E.topRightCorner<3, 1>() / p.translation_sigma;
  r.tail<3>() = so3_log(E.topLeftCorner<3, 3>()) / p.rotation_sigma;
  return r;
}
}  // namespace detail

/// Refines all poses together; poses[0] stays fixed.
/// @param poses initial T_world_node of every node (e.g. chained frame-to-frame estimates)
/// @throws c2f::invalid_argument on no poses, an edge naming a missing node or itself, a weight <= 0,
///         NaN values, or sigmas <= 0
[[nodiscard]] inline PoseGraphResult optimize_pose_graph(const std::vector<Eigen::Matrix4d>& poses,
                                                         const std::vector<PoseGraphEdge>& edges,
                                                         const PoseGraphParams& params = {}) {
  const char* fn = "optimize_pose_graph: ";
  detail::require(!poses.empty(), fn, "no poses");
  detail::require(params.translation_sigma > 0 && params.rotation_sigma > 0, fn, "sigmas must be > 0");
  for (const auto& T : poses) detail::require(T.allFinite(), fn, "a pose is NaN or infinite");
  for (const auto& e : edges) {
    detail::require(e.i < poses.size() && e.j < poses.size(), fn, "edge (", e.i, ", ", e.j, ") names a node past ",
                    poses.size() - 1);
    detail::require(e.i != e.j, fn, "edge (", e.i, ", ", e.j, ") joins a node to itself");
    detail::require(e.weight > 0 && std::isfinite(e.weight), fn, "edge (", e.i, ", ", e.j, ") has weight <= 0");
    detail::require(e.Z_ij.allFinite(), fn, "edge (", e.i, ", ", e.j, ") is NaN or infinite");
  }
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  PoseGraphResult res;
  res.poses = poses;
  auto cost = [&](const std::vector<Eigen::Matrix4d>& T) {
    double c = 0;
    for (const auto& e : edges) c += e.weight * detail::edge_error(T[e.i], T[e.j], e, params).squaredNorm();
    return c;
  };
  res.initial_cost = res.final_cost = cost(res.poses);
  const std::size_t n = poses.size();
  if (n < 2 || edges.empty()) return res;
  const Eigen::Index dim = Eigen::Index(6 * (n - 1));  // node 0 is fixed
  for (std::size_t it = 0; it < params.max_iterations; ++it) {
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(dim, dim);
    Eigen::VectorXd b = Eigen::VectorXd::Zero(dim);
    for (const auto& e : edges) {
      const Vec6 r0 = detail::edge_error(res.poses[e.i], res.poses[e.j], e, params);
      Eigen::Matrix<double, 6, 12> J;
      const double h = 1e-7;
      for (int k = 0; k < 12; ++k) {  // central differences on the two nodes' perturbations
        Vec6 d = Vec6::Zero();
        d(k % 6) = h;
        const bool on_i = k < 6;
        const Eigen::Matrix4d& Ti = res.poses[e.i];
        const Eigen::Matrix4d& Tj = res.poses[e.j];
        const Vec6 rp = on_i ? detail::edge_error(detail::perturb(Ti, d), Tj, e, params)
                             : detail::edge_error(Ti, detail::perturb(Tj, d), e, params);
        const Vec6 rm = on_i ? detail::edge_error(detail::perturb(Ti, -d), Tj, e, params)
                             : detail::edge_error(Ti, detail::perturb(Tj, -d), e, params);
        J.col(k) = (rp - rm) / (2 * h);
      }
      const std::size_t nodes[2] = {e.i, e.j};
      for (int a = 0; a < 2; ++a) {
        if (nodes[a] == 0) continue;
        const Eigen::Index ra = Eigen::Index(6 * (nodes[a] - 1));
        b.segment<6>(ra) += e.weight * J.middleCols<6>(6 * a).transpose() * r0;
        for (int c = 0; c < 2; ++c) {
          if (nodes[c] == 0) continue;
          const Eigen::Index rc = Eigen::Index(6 * (nodes[c] - 1));
          H.block<6, 6>(ra, rc) += e.weight * J.middleCols<6>(6 * a).transpose() * J.middleCols<6>(6 * c);
        }
      }
    }
    H.diagonal().array() += 1e-9;  // nodes no edge reaches stay where they are
    const Eigen::VectorXd step = H.ldlt().solve(-b);
    if (!step.allFinite()) break;
    std::vector<Eigen::Matrix4d> next = res.poses;
    for (std::size_t k = 1; k < n; ++k)
      next[k] = detail::perturb(res.poses[k], step.segment<6>(Eigen::Index(6 * (k - 1))));
    const double c = cost(next);
    ++res.iterations;
    if (c > res.final_cost) break;  // Gauss-Newton overshot: keep the last poses
    res.poses = std::move(next);
    res.final_cost = c;
    if (step.norm() < params.step_epsilon) break;
  }
  return res;
}

}  // namespace c2f
