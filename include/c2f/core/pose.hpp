#pragma once
/// @file
/// Rigid poses as 4x4 matrices (the PCL and Eigen convention): `T_b_a` maps coordinates of frame a
/// into frame b, so `T_c_a = T_c_b * T_b_a`. Helpers to apply, compose and compare them.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace c2f {

/// Rotation and translation difference of two poses.
struct PoseError {
  double translation = 0.0;  ///< distance between the translations [m]
  double rotation = 0.0;     ///< angle of R_a^T R_b [rad], in [0, pi]
};

/// The error of pose `estimate` against `reference` (both T_scene_model).
inline PoseError pose_error(const Eigen::Matrix4f& estimate, const Eigen::Matrix4f& reference) {
  const Eigen::Matrix3d Ra = estimate.topLeftCorner<3, 3>().cast<double>();
  const Eigen::Matrix3d Rb = reference.topLeftCorner<3, 3>().cast<double>();
  // Through the quaternion (atan2), which stays accurate for tiny angles where acos(trace) does not.
  const double angle = Eigen::AngleAxisd(Eigen::Quaterniond(Ra.transpose() * Rb).normalized()).angle();
  return {(estimate.topRightCorner<3, 1>() - reference.topRightCorner<3, 1>()).cast<double>().norm(),
          std::min(angle, 2.0 * 3.14159265358979323846 - angle)};
}

/// The inverse of a rigid pose.
inline Eigen::Matrix4f inverse_pose(const Eigen::Matrix4f& T) {
  Eigen::Matrix4f inv = Eigen::Matrix4f::Identity();
  inv.topLeftCorner<3, 3>() = T.topLeftCorner<3, 3>().transpose();
  inv.topRightCorner<3, 1>() = -(T.topLeftCorner<3, 3>().transpose() * T.topRightCorner<3, 1>());
  return inv;
}

/// Applies a pose to 3 x N points.
inline Eigen::Matrix3Xf transform_points(const Eigen::Matrix4f& T, const Eigen::Matrix3Xf& points) {
  return (T.topLeftCorner<3, 3>() * points).colwise() + T.topRightCorner<3, 1>();
}

/// Applies the rotation of a pose to 3 x N normals.
inline Eigen::Matrix3Xf transform_normals(const Eigen::Matrix4f& T, const Eigen::Matrix3Xf& normals) {
  return T.topLeftCorner<3, 3>() * normals;
}

/// A pose from an axis-angle rotation [rad] and a translation [m].
inline Eigen::Matrix4f make_pose(const Eigen::Vector3f& axis, float angle, const Eigen::Vector3f& translation) {
  Eigen::Matrix4f T = Eigen::Matrix4f::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisf(angle, axis.normalized()).toRotationMatrix();
  T.topRightCorner<3, 1>() = translation;
  return T;
}

/// Re-orthonormalises the rotation block (SVD), so that repeated compositions stay rigid.
inline Eigen::Matrix4f orthonormalize_pose(const Eigen::Matrix4f& T) {
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>().cast<double>();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  if ((U * svd.matrixV().transpose()).determinant() < 0) U.col(2) = -U.col(2);
  Eigen::Matrix4f out = T;
  out.topLeftCorner<3, 3>() = (U * svd.matrixV().transpose()).cast<float>();
  out.row(3) << 0, 0, 0, 1;
  return out;
}

}  // namespace c2f
