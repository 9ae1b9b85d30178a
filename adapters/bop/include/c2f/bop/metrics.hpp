#pragma once
/// @file
/// The pose-error functions of the BOP benchmark, as the BOP toolkit defines them (bop_toolkit_lib/pose_error.py,
/// misc.get_symmetry_transformations; Hodan et al., "BOP Challenge 2020 on 6D Object Localization", Section 2.2):
///   MSSD  max over the model points of the 3D distance, minimised over the model's symmetries [m]
///   MSPD  max over the model points of the 2D distance of their projections, minimised over the symmetries [px]
///   ADD   mean 3D distance of corresponding model points (Hinterstoisser et al. 2012) [m]
///   ADI   (ADD-S) mean distance of each point to the closest point of the other posed model [m]
/// and the recall of the challenges: per image and object, the estimates of highest score (as many as the
/// instances annotated) are matched greedily, in descending score, each to the unmatched instance of lowest
/// error below the threshold; recall = matched instances / annotated instances, averaged over the thresholds
/// (MSSD: 0.05 ... 0.5 of the diameter, MSPD: 5 ... 50 px at an image width of 640). VSD needs the models'
/// surfaces rendered into the depth image and is not computed here.
/// Eigen only.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "c2f/search/indexed_cloud.hpp"

namespace c2f::bop {

/// The symmetry transformations of a model (identity first), continuous ones discretised so that no model
/// point moves more than `max_step` of the diameter between two steps (the toolkit's max_sym_disc_step,
/// 0.01). Each is T_model_model [m].
inline std::vector<Eigen::Matrix4d> symmetry_transformations(const std::vector<Eigen::Matrix4d>& discrete,
                                                             const std::vector<Eigen::Vector3d>& continuous_axes,
                                                             const std::vector<Eigen::Vector3d>& continuous_offsets,
                                                             double max_step = 0.01) {
  std::vector<Eigen::Matrix4d> disc{Eigen::Matrix4d::Identity()};
  for (const auto& T : discrete) disc.push_back(T);
  std::vector<Eigen::Matrix4d> cont{Eigen::Matrix4d::Identity()};
  const std::size_t steps = std::size_t(std::ceil(M_PI / std::max(max_step, 1e-4)));
  for (std::size_t c = 0; c < continuous_axes.size() && c < continuous_offsets.size(); ++c)
    for (std::size_t i = 1; i < steps; ++i) {
      Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
      T.topLeftCorner<3, 3>() =
          Eigen::AngleAxisd(2.0 * M_PI * double(i) / double(steps), continuous_axes[c].normalized()).toRotationMatrix();
      T.topRightCorner<3, 1>() = -T.topLeftCorner<3, 3>() * continuous_offsets[c] + continuous_offsets[c];
      cont.push_back(T);
    }
  std::vector<Eigen::Matrix4d> out;
  for (const auto& Tc : cont)
    for (const auto& Td : disc) out.push_back(Tc * Td);
  return out;
}

/// MSSD of the estimate T_e against the truth T_g (both T_scene_model) over model points [m].
inline double mssd(const Eigen::Matrix4d& T_e, const Eigen::Matrix4d& T_g, const Eigen::Matrix3Xd& points,
                   const std::vector<Eigen::Matrix4d>& symmetries) {
  const Eigen::Matrix3Xd pe = (T_e.topLeftCorner<3, 3>() * points).colwise() + T_e.topRightCorner<3, 1>();
  double best = std::numeric_limits<double>::infinity();
  for (const auto& S : symmetries) {
    const Eigen::Matrix4d T = T_g * S;
    const Eigen::Matrix3Xd pg = (T.topLeftCorner<3, 3>() * points).colwise() + T.topRightCorner<3, 1>();
    best = std::min(best, (pe - pg).colwise().norm().maxCoeff());
  }
  return best;
}

/// MSPD of the estimate against the truth, projected with the intrinsics K [px].
inline double mspd(const Eigen::Matrix4d& T_e, const Eigen::Matrix4d& T_g, const Eigen::Matrix3d& K,
                   const Eigen::Matrix3Xd& points, const std::vector<Eigen::Matrix4d>& symmetries) {
  auto project = [&](const Eigen::Matrix4d& T) {
    const Eigen::Matrix3Xd c = K * ((T.topLeftCorner<3, 3>() * points).colwise() + T.topRightCorner<3, 1>());
    Eigen::Matrix2Xd uv(2, c.cols());
    for (Eigen::Index i = 0; i < c.cols(); ++i) uv.col(i) = c.col(i).head<2>() / c(2, i);
    return uv;
  };
  const Eigen::Matrix2Xd pe = project(T_e);
  double best = std::numeric_limits<double>::infinity();
  for (const auto& S : symmetries) best = std::min(best, (pe - project(T_g * S)).colwise().norm().maxCoeff());
  return best;
}

/// ADD: mean distance of corresponding model points [m].
inline double add(const Eigen::Matrix4d& T_e, const Eigen::Matrix4d& T_g, const Eigen::Matrix3Xd& points) {
  const Eigen::Matrix3d dR = T_e.topLeftCorner<3, 3>() - T_g.topLeftCorner<3, 3>();
  const Eigen::Vector3d dt = T_e.topRightCorner<3, 1>() - T_g.topRightCorner<3, 1>();
  return ((dR * points).colwise() + dt).colwise().norm().mean();
}

/// ADI (ADD-S): mean distance of each estimated point to the closest true point [m].
inline double adi(const Eigen::Matrix4d& T_e, const Eigen::Matrix4d& T_g, const Eigen::Matrix3Xd& points) {
  const Eigen::Matrix3Xf pg =
      ((T_g.topLeftCorner<3, 3>() * points).colwise() + T_g.topRightCorner<3, 1>()).cast<float>();
  const Eigen::Matrix3Xf pe =
      ((T_e.topLeftCorner<3, 3>() * points).colwise() + T_e.topRightCorner<3, 1>()).cast<float>();
  return mean_nearest_distance(IndexedCloud<>(pg), pe);
}

/// The thresholds of the BOP recalls: MSSD as shares of the diameter, MSPD in pixels at width 640.
inline std::vector<double> recall_thresholds() { return {0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5}; }

/// Greedy matching of one image and object, BOP's way: `errors[e][g]` is the error of estimate e (in descending
/// score, already cut to the number of annotated instances) against instance g. Returns the instances matched
/// below `threshold`.
inline std::size_t matched_instances(const std::vector<std::vector<double>>& errors, std::size_t instances,
                                     double threshold) {
  std::vector<bool> taken(instances, false);
  std::size_t matched = 0;
  for (const auto& row : errors) {
    std::size_t best = instances;
    double best_e = threshold;
    for (std::size_t g = 0; g < instances && g < row.size(); ++g)
      if (!taken[g] && row[g] < best_e) best_e = row[g], best = g;
    if (best < instances) taken[best] = true, ++matched;
  }
  return matched;
}

}  // namespace c2f::bop
