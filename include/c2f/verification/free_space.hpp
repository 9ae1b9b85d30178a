#pragma once
/// @file
/// Free-space check of a pose hypothesis against the scene's depth image: a model point that projects
/// onto a pixel whose measured depth lies clearly *behind* it would have hidden what the sensor saw
/// there, so the hypothesis puts matter where there is none. That holds whichever way the point's surface
/// faces: a ray meets a surface turned away from the camera as surely as one turned towards it, which
/// matters for open models (trained on a turntable, a cup's model has no outer bottom, and upside down
/// its inner floor faces away from a camera that looks into the real cup). Occluded model points
/// (the measured depth is in front) and pixels without depth say nothing. This rejects a model that
/// explains its segment but sticks out of it into empty space (a bottle laid over a can, a large box
/// over a small one), which the segment-side checks cannot see.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"

namespace c2f {

/// A depth image with pinhole intrinsics (camera x right, y down, z forward); NaN where there is no depth.
struct DepthImage {
  int width = 0, height = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  std::vector<float> depth;  ///< row-major, z [m]
  bool empty() const { return depth.empty(); }
  float at(int u, int v) const { return depth[std::size_t(v) * std::size_t(width) + std::size_t(u)]; }

  std::size_t outliers = 0;  ///< valid points off the fitted camera's rays, left out (NaN depth)
  /// 0: each pixel holds its own depth. w > 0: each pixel holds the nearest depth over the (2 w + 1)^2 pixels
  /// around it (nearest_over(w)), so free_space_check with FreeSpaceParams::window == w reads one pixel.
  int nearest_window = 0;

  /// This image with each pixel's depth the nearest (smallest) over the (2 window + 1)^2 pixels around it that lie
  /// in the image, NaN where none of them has a depth: what free_space_check tests against with that window,
  /// made once for the many poses tested in one scene (the same results).
  /// @throws c2f::invalid_argument when window < 0 or this image is already one of nearest depths
  DepthImage nearest_over(int window) const {
    detail::require(window >= 0 && nearest_window == 0, "DepthImage::nearest_over: window must be >= 0 on an image of ",
                    "measured depths, got window ", window, " on one of nearest depths over ", nearest_window);
    detail::require(depth.size() == std::size_t(std::max(width, 0)) * std::size_t(std::max(height, 0)),
                    "DepthImage::nearest_over: ", depth.size(), " depths for ", width, " x ", height, " pixels");
    DepthImage out = *this;
    out.nearest_window = window;
    if (empty()) return out;
    window = std::min(window, std::max(width, height));  // wider reaches no further pixel
    constexpr float inf = std::numeric_limits<float>::infinity();
    const std::size_t w = std::size_t(width);
    std::vector<float> rows(depth.size());  // the nearest along each row first; the minimum is separable
    for (int v = 0; v < height; ++v)
      for (int u = 0; u < width; ++u) {
        float z = inf;
        for (int uu = std::max(0, u - window); uu <= std::min(width - 1, u + window); ++uu) {
          const float d = at(uu, v);
          if (std::isfinite(d) && d < z) z = d;
        }
        rows[std::size_t(v) * w + std::size_t(u)] = z;
      }
    for (int v = 0; v < height; ++v)
      for (int u = 0; u < width; ++u) {
        float z = inf;
        for (int vv = std::max(0, v - window); vv <= std::min(height - 1, v + window); ++vv)
          z = std::min(z, rows[std::size_t(vv) * w + std::size_t(u)]);
        out.depth[std::size_t(v) * w + std::size_t(u)] = z < inf ? z : std::numeric_limits<float>::quiet_NaN();
      }
    return out;
  }

  /// From an organized cloud (point (u, v) in column v * width + u, NaN where invalid); the intrinsics
  /// are fitted to the points by least squares (u = fx x / z + cx, v = fy y / z + cy), three times, each
  /// time without the points more than max(0.5 px, 3 x the median) off the last fit: a few outlier pixels
  /// (a flying point, a corrupt pixel) are left out of the image, not taken for a non-camera frame.
  /// @throws c2f::invalid_argument when sizes disagree, fewer than 100 valid points fix the intrinsics, or
  ///         the points are not in a camera frame (over 10% of them off the fit, or an RMS reprojection
  ///         of 0.5 px or more over the rest)
  static DepthImage from_organized(const Eigen::Matrix3Xf& xyz, int width, int height) {
    detail::require(width > 0 && height > 0 && xyz.cols() == Eigen::Index(width) * height,
                    "DepthImage::from_organized: ", xyz.cols(), " points are not ", width, " x ", height);
    DepthImage d;
    d.width = width;
    d.height = height;
    d.depth.assign(std::size_t(xyz.cols()), std::numeric_limits<float>::quiet_NaN());
    std::vector<std::uint32_t> valid;  // pixels with a point in front of the camera
    for (int v = 0; v < height; ++v)
      for (int u = 0; u < width; ++u) {
        const Eigen::Vector3f p = xyz.col(Eigen::Index(v) * width + u);
        if (p.allFinite() && p.z() > 0) valid.push_back(std::uint32_t(Eigen::Index(v) * width + u));
      }
    detail::require(valid.size() >= 100, "DepthImage::from_organized: only ", valid.size(), " valid points");
    std::vector<float> residual(valid.size(), 0.0f);
    float keep_below = std::numeric_limits<float>::infinity();
    std::size_t kept = 0;
    double rms = 0;
    for (int round = 0; round < 3; ++round) {
      detail::require(d.fit(xyz, valid, residual, keep_below),
                      "DepthImage::from_organized: the points do not fix the intrinsics");
      std::vector<float> sorted = residual;
      std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(sorted.size() / 2), sorted.end());
      const float limit = std::max(0.5f, 3.0f * sorted[sorted.size() / 2]);
      kept = 0, rms = 0;
      for (float r : residual)
        if (r <= limit) ++kept, rms += double(r) * r;
      rms = std::sqrt(rms / double(std::max<std::size_t>(kept, 1)));
      keep_below = limit;
    }
    detail::require(double(kept) >= 0.9 * double(valid.size()) && rms < 0.5,
                    "DepthImage::from_organized: the points are not in a pinhole camera's frame (", rms,
                    " px RMS from the best fit, ", valid.size() - kept, " of ", valid.size(), " points off it)");
    for (std::size_t k = 0; k < valid.size(); ++k)
      if (residual[k] <= keep_below) d.depth[valid[k]] = xyz(2, Eigen::Index(valid[k]));
    d.outliers = valid.size() - kept;
    return d;
  }

 private:
  /// Fits the intrinsics to the valid points whose residual is below `keep_below`, then sets every valid
  /// point's residual [px] to the new fit. False when the points fix no intrinsics.
  bool fit(const Eigen::Matrix3Xf& xyz, const std::vector<std::uint32_t>& valid, std::vector<float>& residual,
           float keep_below) {
    double n = 0, sa = 0, saa = 0, su = 0, sau = 0, sb = 0, sbb = 0, sv = 0, sbv = 0;
    for (std::size_t k = 0; k < valid.size(); ++k) {
      if (!(residual[k] <= keep_below)) continue;
      const Eigen::Vector3f p = xyz.col(Eigen::Index(valid[k]));
      const double u = valid[k] % std::uint32_t(width), v = valid[k] / std::uint32_t(width);
      const double a = p.x() / p.z(), b = p.y() / p.z();
      n += 1, sa += a, saa += a * a, su += u, sau += a * u, sb += b, sbb += b * b, sv += v, sbv += b * v;
    }
    const double da = n * saa - sa * sa, db = n * sbb - sb * sb;
    if (!(n >= 100 && da > 0 && db > 0)) return false;
    fx = float((n * sau - sa * su) / da);
    cx = float((su - fx * sa) / n);
    fy = float((n * sbv - sb * sv) / db);
    cy = float((sv - fy * sb) / n);
    for (std::size_t k = 0; k < valid.size(); ++k) {
      const Eigen::Vector3f p = xyz.col(Eigen::Index(valid[k]));
      const double du = fx * p.x() / p.z() + cx - double(valid[k] % std::uint32_t(width)),
                   dv = fy * p.y() / p.z() + cy - double(valid[k] / std::uint32_t(width));
      residual[k] = float(std::sqrt(du * du + dv * dv));
    }
    return std::isfinite(fx) && std::isfinite(fy) && std::isfinite(cx) && std::isfinite(cy);
  }
};

struct FreeSpaceParams {
  float tolerance = 0.015f;      ///< measured depth this far behind a model point is a violation [m]
  float min_view_cosine = 0.3f;  ///< model points whose normal is more grazing to the ray are not tested
  bool back_faces = true;        ///< also test points whose normal faces away from the camera
  /// The measured depth a point is tested against is the nearest over the (2 window + 1)^2 pixels around
  /// its own, >= 0: a point on an object's outline (a rim, the edge of a blade) rounds onto a pixel just past
  /// it half the time, where the sensor saw the table; the pixels beside it saw the object. Free space that
  /// a wrong pose fills spans many pixels and stays.
  int window = 1;
};

struct FreeSpaceResult {
  std::size_t tested = 0;      ///< model points tested (not grazing) inside the image with a measured depth
  std::size_t explained = 0;   ///< measured depth within the tolerance
  std::size_t violations = 0;  ///< measured depth behind the model point
  double violation_ratio() const { return tested ? double(violations) / double(tested) : 0.0; }
};

/// Tests the posed model's points (model frame, with normals) against the depth image: each point against the
/// nearest depth over params.window, which an image made by DepthImage::nearest_over(params.window) holds already.
/// @throws c2f::invalid_argument when sizes disagree, a parameter is out of range, or the image holds the nearest
///         depths over another window than params.window
inline FreeSpaceResult free_space_check(const Eigen::Matrix3Xf& points, const Eigen::Matrix3Xf& normals,
                                        const Eigen::Matrix4f& T_scene_model, const DepthImage& image,
                                        const FreeSpaceParams& params = {}) {
  detail::require(normals.cols() == points.cols(), "free_space_check: ", points.cols(), " points but ", normals.cols(),
                  " normals");
  detail::require(params.window >= 0, "free_space_check: window must be >= 0, got ", params.window);
  detail::require(params.tolerance > 0.0f && params.min_view_cosine >= 0.0f && params.min_view_cosine < 1.0f,
                  "free_space_check: tolerance must be > 0 and min_view_cosine in [0, 1)");
  detail::require(image.nearest_window == 0 || image.nearest_window == params.window, "free_space_check: the image ",
                  "holds the nearest depths over a window of ", image.nearest_window, ", the check asks for ",
                  params.window);
  FreeSpaceResult r;
  if (image.empty()) return r;
  const int window = params.window - image.nearest_window;  // 0 on an image of nearest depths: one pixel
  const Eigen::Isometry3f T(T_scene_model);
  const Eigen::Matrix3f R = T.linear();
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Vector3f q = T * Eigen::Vector3f(points.col(i));
    if (!(q.z() > 0)) continue;
    const Eigen::Vector3f n = R * Eigen::Vector3f(normals.col(i));
    const float facing = -n.dot(q), bound = params.min_view_cosine * q.norm() * n.norm();
    if (params.back_faces ? std::abs(facing) < bound : facing < bound) continue;  // grazing (or facing away)
    const int u = int(std::lround(image.fx * q.x() / q.z() + image.cx));
    const int v = int(std::lround(image.fy * q.y() / q.z() + image.cy));
    if (u < 0 || v < 0 || u >= image.width || v >= image.height) continue;
    float z = std::numeric_limits<float>::infinity();
    for (int dv = -window; dv <= window; ++dv)
      for (int du = -window; du <= window; ++du) {
        const int uu = u + du, vv = v + dv;
        if (uu < 0 || vv < 0 || uu >= image.width || vv >= image.height) continue;
        const float d = image.at(uu, vv);
        if (std::isfinite(d) && d < z) z = d;
      }
    if (!std::isfinite(z)) continue;
    ++r.tested;
    if (z > q.z() + params.tolerance)
      ++r.violations;
    else if (z > q.z() - params.tolerance)
      ++r.explained;
  }
  return r;
}

}  // namespace c2f
