#pragma once
/// @file
/// A z-buffer rasteriser of textured triangle meshes into a pinhole camera (depth, normal, colour and
/// the id of the mesh seen at each pixel), and a Kinect-like sensor model applied to its depth.
/// Conventions as PCL's organized Kinect clouds: camera x right, y down, z forward; pixel (u, v) looks
/// along ((u - cx) / fx, (v - cy) / fy, 1); depth is z.
///
/// The depth of a pixel is that of the triangle's plane along the pixel's ray (1/z is interpolated
/// linearly in the image, which is exact for planes), so a noise-free rendering lies on the mesh.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "c2f/core/detail/random.hpp"
#include "mesh.hpp"

namespace c2f::synth {

struct Camera {
  int width = 640, height = 480;
  float fx = 525.0f, fy = 525.0f, cx = 319.5f, cy = 239.5f;
};

/// What the rasteriser writes per pixel; depth NaN where nothing is seen.
struct RenderBuffers {
  int width = 0, height = 0;
  std::vector<float> depth;             ///< z [m]
  std::vector<Eigen::Vector3f> normal;  ///< camera frame, facing the camera
  std::vector<Eigen::Vector3f> colour;  ///< [0, 1]
  std::vector<std::int32_t> id;         ///< the instance id given to render(), -1 for none
  RenderBuffers(int w, int h)
      : width(w),
        height(h),
        depth(std::size_t(w) * std::size_t(h), std::numeric_limits<float>::quiet_NaN()),
        normal(depth.size(), Eigen::Vector3f::Zero()),
        colour(depth.size(), Eigen::Vector3f::Zero()),
        id(depth.size(), -1) {}
  Eigen::Vector3f point(const Camera& c, int u, int v) const {
    const float z = depth[std::size_t(v) * std::size_t(width) + std::size_t(u)];
    return {(float(u) - c.cx) / c.fx * z, (float(v) - c.cy) / c.fy * z, z};
  }
};

/// One mesh placed in the camera frame.
struct Instance {
  const Mesh* mesh = nullptr;
  Eigen::Isometry3f T_camera_model = Eigen::Isometry3f::Identity();
  std::int32_t id = 0;
};

/// Lighting for colours: Lambert with one directional light plus ambient.
struct Lighting {
  Eigen::Vector3f towards_light = Eigen::Vector3f(0.3f, -0.8f, -0.5f).normalized();  ///< camera frame
  float ambient = 0.35f;
};

/// Rasterises the instances into `out` (z-buffered against what it holds already).
inline void render(const std::vector<Instance>& instances, const Camera& cam, RenderBuffers& out,
                   const Lighting& light = {}) {
  const float near_z = 0.05f;
  std::vector<float> zbuf(out.depth.size(), std::numeric_limits<float>::infinity());
  for (std::size_t i = 0; i < zbuf.size(); ++i)
    if (std::isfinite(out.depth[i])) zbuf[i] = out.depth[i];
  for (const Instance& inst : instances) {
    const Mesh& m = *inst.mesh;
    std::vector<Eigen::Vector3f> pc(m.vertices.size());
    for (std::size_t i = 0; i < pc.size(); ++i) pc[i] = inst.T_camera_model * m.vertices[i];
    for (std::size_t f = 0; f < m.faces.size(); ++f) {
      const Eigen::Vector3f& a = pc[m.faces[f][0]];
      const Eigen::Vector3f& b = pc[m.faces[f][1]];
      const Eigen::Vector3f& c = pc[m.faces[f][2]];
      if (a.z() < near_z || b.z() < near_z || c.z() < near_z) continue;
      Eigen::Vector3f n = (b - a).cross(c - a);
      const float nn = n.norm();
      if (!(nn > 0)) continue;
      n /= nn;
      if (n.dot(a) > 0) n = -n;  // face the camera (meshes are not assumed closed or consistently wound)
      // projections
      const Eigen::Vector2f pa(cam.fx * a.x() / a.z() + cam.cx, cam.fy * a.y() / a.z() + cam.cy);
      const Eigen::Vector2f pb(cam.fx * b.x() / b.z() + cam.cx, cam.fy * b.y() / b.z() + cam.cy);
      const Eigen::Vector2f pcc(cam.fx * c.x() / c.z() + cam.cx, cam.fy * c.y() / c.z() + cam.cy);
      const float area = (pb - pa).x() * (pcc - pa).y() - (pb - pa).y() * (pcc - pa).x();
      if (std::abs(area) < 1e-12f) continue;
      const int u0 = std::max(0, int(std::ceil(std::min({pa.x(), pb.x(), pcc.x()}))));
      const int u1 = std::min(cam.width - 1, int(std::floor(std::max({pa.x(), pb.x(), pcc.x()}))));
      const int v0 = std::max(0, int(std::ceil(std::min({pa.y(), pb.y(), pcc.y()}))));
      const int v1 = std::min(cam.height - 1, int(std::floor(std::max({pa.y(), pb.y(), pcc.y()}))));
      const float shade = light.ambient + (1 - light.ambient) * std::max(0.0f, n.dot(light.towards_light));
      const auto& uv = m.uvs[f];
      for (int v = v0; v <= v1; ++v)
        for (int u = u0; u <= u1; ++u) {
          const Eigen::Vector2f p{float(u), float(v)};
          auto edge = [](const Eigen::Vector2f& s, const Eigen::Vector2f& t, const Eigen::Vector2f& q) {
            return (t - s).x() * (q - s).y() - (t - s).y() * (q - s).x();
          };
          float w0 = edge(pb, pcc, p) / area, w1 = edge(pcc, pa, p) / area, w2 = edge(pa, pb, p) / area;
          if (w0 < -1e-6f || w1 < -1e-6f || w2 < -1e-6f) continue;
          // perspective-correct: 1/z is linear in the image
          const float inv_z = w0 / a.z() + w1 / b.z() + w2 / c.z();
          const float z = 1.0f / inv_z;
          const std::size_t k = std::size_t(v) * std::size_t(cam.width) + std::size_t(u);
          if (!(z < zbuf[k])) continue;
          // exact plane depth along the pixel's ray
          const Eigen::Vector3f ray((float(u) - cam.cx) / cam.fx, (float(v) - cam.cy) / cam.fy, 1.0f);
          const float denom = n.dot(ray);
          const float z_plane = std::abs(denom) > 1e-9f ? n.dot(a) / denom : z;
          zbuf[k] = z;
          out.depth[k] = z_plane;
          out.normal[k] = n;
          out.id[k] = inst.id;
          const float pw0 = w0 / a.z() * z, pw1 = w1 / b.z() * z, pw2 = w2 / c.z() * z;
          out.colour[k] = (shade * m.texture.sample(pw0 * uv[0] + pw1 * uv[1] + pw2 * uv[2])).cwiseMin(1.0f);
        }
    }
  }
}

/// A Kinect-like depth sensor: axial noise growing with z^2 (Nguyen et al. 2012: sigma = 1.2 mm +
/// 1.9 mm (z - 0.4 m)^2), depth from 1/8-pixel disparity quantisation (baseline 7.5 cm), holes where
/// the surface is seen at a grazing angle or lies just behind a depth edge (the projector's shadow),
/// a range limit, and colour noise.
struct SensorModel {
  bool noise = true;                ///< false: exact depth (for checks of the ground truth)
  float sigma_base = 0.0012f;       ///< [m]
  float sigma_quadratic = 0.0019f;  ///< [m / m^2], times (z - 0.4)^2
  float baseline = 0.075f;          ///< [m]
  float disparity_step = 0.125f;    ///< [pixel]; 0: no quantisation (a laser scanner)
  float grazing_cosine = 0.17f;     ///< below: always a hole (80 degrees)
  float grazing_ramp = 0.12f;       ///< holes with a probability falling to 0 over this many cosine units above
  float edge_jump = 0.03f;          ///< depth edge [m]
  int edge_width = 2;               ///< pixels behind an edge that may be lost
  float edge_dropout = 0.6f;        ///< their probability of being lost
  float max_range = 3.5f;           ///< [m]
  float colour_sigma = 0.015f;
};

/// A laser scanner's noise as SensorModel: a fifth of a millimetre, no disparity steps, holes only at grazing
/// angles and behind depth edges.
inline SensorModel laser_sensor() {
  SensorModel s;
  s.sigma_base = 0.0002f;
  s.sigma_quadratic = 0.0f;
  s.disparity_step = 0.0f;
  s.colour_sigma = 0.0f;
  return s;
}

namespace detail_render {
inline float gaussian(detail::SplitMix64& rng) {
  const double u1 = std::max(rng.uniform(), 1e-300), u2 = rng.uniform();
  return float(std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2));
}
}  // namespace detail_render

/// Applies the sensor model to the buffers in place (depth NaN where a hole is made; seeded).
inline void apply_sensor(RenderBuffers& b, const Camera& cam, const SensorModel& s, std::uint64_t seed) {
  const std::size_t w = std::size_t(b.width), h = std::size_t(b.height);
  detail::SplitMix64 rng(seed, 0x5e45);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<float> depth = b.depth;
  for (std::size_t v = 0; v < h; ++v)
    for (std::size_t u = 0; u < w; ++u) {
      const std::size_t k = v * w + u;
      const float z = b.depth[k];
      if (!std::isfinite(z)) continue;
      // draw the same number of values for every valid pixel, whatever happens to it
      const float g = detail_render::gaussian(rng);
      const double p_hole = rng.uniform(), p_edge = rng.uniform();
      const float gc0 = detail_render::gaussian(rng), gc1 = detail_render::gaussian(rng),
                  gc2 = detail_render::gaussian(rng);
      if (!s.noise) continue;
      if (z > s.max_range) {
        depth[k] = nan;
        continue;
      }
      const Eigen::Vector3f ray =
          Eigen::Vector3f((float(u) - cam.cx) / cam.fx, (float(v) - cam.cy) / cam.fy, 1).normalized();
      const float cosine = std::abs(b.normal[k].dot(ray));
      if (cosine < s.grazing_cosine || (cosine < s.grazing_cosine + s.grazing_ramp &&
                                        p_hole < 1.0 - double((cosine - s.grazing_cosine) / s.grazing_ramp))) {
        depth[k] = nan;
        continue;
      }
      bool behind_edge = false;
      for (int d = 1; d <= s.edge_width && !behind_edge; ++d)
        for (const auto& [du, dv] : {std::pair<int, int>{-d, 0}, {d, 0}, {0, -d}, {0, d}}) {
          const long uu = long(u) + du, vv = long(v) + dv;
          if (uu < 0 || vv < 0 || uu >= long(w) || vv >= long(h)) continue;
          const float zn = b.depth[std::size_t(vv) * w + std::size_t(uu)];
          if (std::isfinite(zn) && zn < z - s.edge_jump) behind_edge = true;
        }
      if (behind_edge && p_edge < s.edge_dropout) {
        depth[k] = nan;
        continue;
      }
      const float sigma = s.sigma_base + s.sigma_quadratic * (z - 0.4f) * (z - 0.4f);
      const float zn = z + sigma * g;
      if (s.disparity_step > 0.0f) {  // a structured-light camera: depth from quantised disparity
        const float bf = s.baseline * cam.fx;
        const float disparity = std::round(bf / zn / s.disparity_step) * s.disparity_step;
        depth[k] = disparity > 0 ? bf / disparity : nan;
      } else {
        depth[k] = zn;
      }
      b.colour[k] = (b.colour[k] + s.colour_sigma * Eigen::Vector3f(gc0, gc1, gc2)).cwiseMax(0.0f).cwiseMin(1.0f);
    }
  b.depth = std::move(depth);
}

}  // namespace c2f::synth
