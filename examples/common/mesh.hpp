#pragma once
/// @file
/// Triangle meshes for the synthetic benchmark (`c2f synth`): the household-like objects the project
/// generates itself (boxes; cans, bottles and mugs as surfaces of revolution; distractor shapes), each
/// with a procedural print-like texture, and OBJ / PLY readers for meshes such as the YCB objects
/// (a mesh without a texture image gets a procedural one over its UVs, or over its shape).
/// Model frames: z up, the object resting on z = 0 for the generated ones; read meshes keep their frame.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "c2f/core/detail/random.hpp"
#include "c2f/core/error.hpp"
#include "c2f/io/cloud_file.hpp"

namespace c2f::synth {

/// An RGB texture image, sampled with wrap-around bilinear interpolation.
struct Texture {
  int width = 0, height = 0;
  std::vector<Eigen::Vector3f> texels;  ///< row-major, colours in [0, 1]
  Eigen::Vector3f sample(Eigen::Vector2f uv) const {
    if (texels.empty()) return Eigen::Vector3f(0.7f, 0.7f, 0.7f);
    const float x = (uv.x() - std::floor(uv.x())) * float(width) - 0.5f;
    const float y = (uv.y() - std::floor(uv.y())) * float(height) - 0.5f;
    const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
    const float fx = x - float(x0), fy = y - float(y0);
    auto at = [&](int xi, int yi) -> const Eigen::Vector3f& {
      xi = ((xi % width) + width) % width;
      yi = ((yi % height) + height) % height;
      return texels[std::size_t(yi) * std::size_t(width) + std::size_t(xi)];
    };
    return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) +
           fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
  }
};

/// Triangles with a UV per corner (so faces may have their own texture regions).
struct Mesh {
  std::string name;
  std::vector<Eigen::Vector3f> vertices;            ///< model frame [m]
  std::vector<std::array<std::uint32_t, 3>> faces;  ///< counter-clockwise seen from outside
  std::vector<std::array<Eigen::Vector2f, 3>> uvs;  ///< one per face corner (same size as faces)
  Texture texture;
  /// Rotational symmetry of the shape about the model's z axis: 0 = none, -1 = continuous (a surface of
  /// revolution), n > 1 = n-fold; `flip_symmetric`: also symmetric under a half turn about x (boxes).
  int z_symmetry = 0;
  bool flip_symmetric = false;
  /// Axis-aligned bounds in the model frame.
  Eigen::AlignedBox3f bounds() const {
    Eigen::AlignedBox3f b;
    for (const auto& v : vertices) b.extend(v);
    return b;
  }
  double area() const {
    double a = 0;
    for (const auto& f : faces)
      a += 0.5 * (vertices[f[1]] - vertices[f[0]]).cross(vertices[f[2]] - vertices[f[0]]).norm();
    return a;
  }
  void add_face(std::uint32_t a, std::uint32_t b, std::uint32_t c, Eigen::Vector2f ua, Eigen::Vector2f ub,
                Eigen::Vector2f uc) {
    faces.push_back({a, b, c});
    uvs.push_back({ua, ub, uc});
  }
};

/// Points sampled uniformly over the surface (area-weighted, seeded): for distances to the true surface and ADD-S.
inline std::vector<Eigen::Vector3f> sample_surface(const Mesh& m, std::size_t n, std::uint64_t seed) {
  std::vector<double> cdf;
  cdf.reserve(m.faces.size());
  double total = 0;
  for (const auto& f : m.faces) {
    total += 0.5 * double((m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm());
    cdf.push_back(total);
  }
  detail::require(total > 0, "sample_surface: mesh '", m.name, "' has no area");
  detail::SplitMix64 rng(seed, 0x5a3f);
  std::vector<Eigen::Vector3f> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto it = std::lower_bound(cdf.begin(), cdf.end(), rng.uniform() * total);
    const auto& f = m.faces[std::size_t(std::min<std::ptrdiff_t>(it - cdf.begin(), std::ptrdiff_t(cdf.size()) - 1))];
    float a = float(rng.uniform()), b = float(rng.uniform());
    if (a + b > 1) {
      a = 1 - a;
      b = 1 - b;
    }
    out.push_back(m.vertices[f[0]] + a * (m.vertices[f[1]] - m.vertices[f[0]]) +
                  b * (m.vertices[f[2]] - m.vertices[f[0]]));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------
// procedural textures

/// A print-like texture: a base colour, bands, blocks of colour and rows of "text" (small dark dashes),
/// all drawn from `seed`, so every object looks like a different product.
inline Texture print_texture(std::uint64_t seed, int size = 256) {
  detail::SplitMix64 rng(seed, 0x7e47);
  auto colour = [&] {
    return Eigen::Vector3f(float(0.15 + 0.8 * rng.uniform()), float(0.15 + 0.8 * rng.uniform()),
                           float(0.15 + 0.8 * rng.uniform()));
  };
  Texture t;
  t.width = t.height = size;
  t.texels.assign(std::size_t(size) * std::size_t(size), colour());
  auto rect = [&](int x0, int y0, int x1, int y1, const Eigen::Vector3f& c) {
    for (int y = std::max(0, y0); y < std::min(size, y1); ++y)
      for (int x = std::max(0, x0); x < std::min(size, x1); ++x)
        t.texels[std::size_t(y) * std::size_t(size) + std::size_t(x)] = c;
  };
  const int bands = 1 + int(rng.below(3));
  for (int b = 0; b < bands; ++b) {
    const int y0 = int(rng.below(std::size_t(size))), h = 8 + int(rng.below(std::size_t(size / 5)));
    rect(0, y0, size, y0 + h, colour());
  }
  const int blocks = 2 + int(rng.below(5));
  for (int b = 0; b < blocks; ++b) {
    const int x0 = int(rng.below(std::size_t(size))), y0 = int(rng.below(std::size_t(size)));
    rect(x0, y0, x0 + 10 + int(rng.below(std::size_t(size / 3))), y0 + 10 + int(rng.below(std::size_t(size / 3))),
         colour());
  }
  const Eigen::Vector3f ink =
      rng.uniform() < 0.5 ? Eigen::Vector3f(0.05f, 0.05f, 0.08f) : Eigen::Vector3f(0.95f, 0.95f, 0.92f);
  const int rows = 3 + int(rng.below(6));
  for (int r = 0; r < rows; ++r) {
    const int y0 = int(rng.below(std::size_t(size - 6)));
    for (int x = int(rng.below(20)); x < size - 8;) {
      const int w = 2 + int(rng.below(7));
      rect(x, y0, x + w, y0 + 4, ink);
      x += w + 1 + int(rng.below(3)) + (rng.uniform() < 0.15 ? 6 : 0);
    }
  }
  return t;
}

// ---------------------------------------------------------------------------------------------------
// generated shapes

/// A box of size (sx, sy, sz), centred on the z axis, resting on z = 0; each face has its own texture region.
inline Mesh make_box(const std::string& name, float sx, float sy, float sz, std::uint64_t seed) {
  Mesh m;
  m.name = name;
  m.texture = print_texture(seed);
  m.z_symmetry = 2;
  const Eigen::Vector3f h(sx / 2, sy / 2, sz);
  // faces as (origin corner, edge u, edge v): outward normal = u x v
  const std::array<std::array<Eigen::Vector3f, 3>, 6> quads = {{
      {Eigen::Vector3f(-h.x(), -h.y(), 0), Eigen::Vector3f(sx, 0, 0), Eigen::Vector3f(0, 0, sz)},   // -y
      {Eigen::Vector3f(h.x(), h.y(), 0), Eigen::Vector3f(-sx, 0, 0), Eigen::Vector3f(0, 0, sz)},    // +y
      {Eigen::Vector3f(h.x(), -h.y(), 0), Eigen::Vector3f(0, sy, 0), Eigen::Vector3f(0, 0, sz)},    // +x
      {Eigen::Vector3f(-h.x(), h.y(), 0), Eigen::Vector3f(0, -sy, 0), Eigen::Vector3f(0, 0, sz)},   // -x
      {Eigen::Vector3f(-h.x(), -h.y(), sz), Eigen::Vector3f(sx, 0, 0), Eigen::Vector3f(0, sy, 0)},  // top
      {Eigen::Vector3f(-h.x(), h.y(), 0), Eigen::Vector3f(sx, 0, 0), Eigen::Vector3f(0, -sy, 0)},   // bottom
  }};
  for (std::size_t q = 0; q < quads.size(); ++q) {
    // subdivide so that the renderer's per-vertex work stays small and textures are not stretched
    const int nu = 4, nv = 4;
    const auto base = std::uint32_t(m.vertices.size());
    for (int j = 0; j <= nv; ++j)
      for (int i = 0; i <= nu; ++i)
        m.vertices.push_back(quads[q][0] + float(i) / nu * quads[q][1] + float(j) / nv * quads[q][2]);
    const float u0 = float(q % 3) / 3.0f, v0 = float(q / 3) / 2.0f;
    auto uv = [&](int i, int j) { return Eigen::Vector2f(u0 + float(i) / nu / 3.0f, v0 + float(j) / nv / 2.0f); };
    auto idx = [&](int i, int j) { return base + std::uint32_t(j * (nu + 1) + i); };
    for (int j = 0; j < nv; ++j)
      for (int i = 0; i < nu; ++i) {
        m.add_face(idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), uv(i, j), uv(i + 1, j), uv(i + 1, j + 1));
        m.add_face(idx(i, j), idx(i + 1, j + 1), idx(i, j + 1), uv(i, j), uv(i + 1, j + 1), uv(i, j + 1));
      }
  }
  if (std::abs(sx - sy) < 1e-6f) m.z_symmetry = 4;
  m.flip_symmetric = false;  // resting on its bottom: a box flipped over is another stable pose, not the same view
  return m;
}

/// A closed surface of revolution about z from a profile of (radius, z) points that starts and ends on
/// the axis (radius 0), traversed so that the outside is on its right when going up the outer wall.
inline Mesh make_revolution(const std::string& name, const std::vector<Eigen::Vector2f>& profile, std::uint64_t seed,
                            int segments = 72) {
  Mesh m;
  m.name = name;
  m.texture = print_texture(seed);
  m.z_symmetry = -1;
  std::vector<float> arc{0.0f};
  for (std::size_t i = 1; i < profile.size(); ++i) arc.push_back(arc.back() + (profile[i] - profile[i - 1]).norm());
  for (std::size_t i = 0; i < profile.size(); ++i)
    for (int s = 0; s <= segments; ++s) {
      const float a = 2.0f * float(M_PI) * float(s) / float(segments);
      m.vertices.emplace_back(profile[i].x() * std::cos(a), profile[i].x() * std::sin(a), profile[i].y());
    }
  const auto row = std::uint32_t(segments + 1);
  for (std::size_t i = 0; i + 1 < profile.size(); ++i)
    for (int s = 0; s < segments; ++s) {
      const std::uint32_t a = std::uint32_t(i) * row + std::uint32_t(s), b = a + 1, c = a + row, d = c + 1;
      auto uv = [&](std::size_t k, int ss) {
        return Eigen::Vector2f(float(ss) / float(segments), arc[k] / arc.back());
      };
      // (a, b, d), (a, d, c): counter-clockwise from outside for a profile going outward then up
      if (profile[i].x() > 0 || profile[i + 1].x() > 0) {
        m.add_face(a, b, d, uv(i, s), uv(i, s + 1), uv(i + 1, s + 1));
        m.add_face(a, d, c, uv(i, s), uv(i + 1, s + 1), uv(i + 1, s));
      }
    }
  return m;
}

/// A can: a closed cylinder of radius r and height h.
inline Mesh make_can(const std::string& name, float r, float h, std::uint64_t seed) {
  return make_revolution(name, {{0, 0}, {r, 0}, {r, h}, {0, h}}, seed);
}

/// A bottle: body of radius r up to 60% of h, a shoulder, a neck of radius r / 3.
inline Mesh make_bottle(const std::string& name, float r, float h, std::uint64_t seed) {
  std::vector<Eigen::Vector2f> p{{0, 0}, {r, 0}, {r, 0.6f * h}};
  const float rn = r / 3;
  for (int i = 1; i <= 6; ++i) {  // rounded shoulder
    const float t = float(i) / 6.0f;
    p.emplace_back(rn + (r - rn) * std::cos(t * float(M_PI) / 2), 0.6f * h + 0.2f * h * std::sin(t * float(M_PI) / 2));
  }
  p.emplace_back(rn, h);
  p.emplace_back(0, h);
  return make_revolution(name, p, seed);
}

/// A mug: an open cylinder of radius r, height h, wall 5 mm, with a handle on +x.
inline Mesh make_mug(const std::string& name, float r, float h, std::uint64_t seed) {
  const float t = 0.005f;
  Mesh m = make_revolution(name, {{0, 0}, {r, 0}, {r, h}, {r - t, h}, {r - t, t}, {0, t}}, seed);
  m.z_symmetry = 0;  // the handle breaks the symmetry
  // handle: a tube of radius 6 mm along a half circle in the xz plane, outside the wall
  const float R = 0.35f * h, tube = 0.006f;
  const Eigen::Vector3f centre(r + 0.002f, 0, 0.5f * h);
  const int along = 24, around = 12;
  const auto base = std::uint32_t(m.vertices.size());
  for (int i = 0; i <= along; ++i) {
    const float a = -float(M_PI) / 2 + float(M_PI) * float(i) / float(along);
    const Eigen::Vector3f c = centre + Eigen::Vector3f(R * 0.8f * std::cos(a), 0, R * std::sin(a));
    const Eigen::Vector3f dir(-0.8f * std::sin(a), 0, std::cos(a));
    const Eigen::Vector3f n1 = dir.cross(Eigen::Vector3f::UnitY()).normalized(), n2 = Eigen::Vector3f::UnitY();
    for (int j = 0; j <= around; ++j) {
      const float b = 2.0f * float(M_PI) * float(j) / float(around);
      m.vertices.push_back(c + tube * (std::cos(b) * n1 + std::sin(b) * n2));
    }
  }
  const auto row = std::uint32_t(around + 1);
  for (int i = 0; i < along; ++i)
    for (int j = 0; j < around; ++j) {
      const std::uint32_t a = base + std::uint32_t(i) * row + std::uint32_t(j), b = a + 1, c = a + row, d = c + 1;
      const Eigen::Vector2f uv(0.9f, 0.5f);
      m.add_face(a, d, b, uv, uv, uv);
      m.add_face(a, c, d, uv, uv, uv);
    }
  return m;
}

/// A lumpy distractor (not in any database): a sphere of radius r deformed by low-frequency bumps.
inline Mesh make_blob(const std::string& name, float r, std::uint64_t seed) {
  detail::SplitMix64 rng(seed, 0xb10b);
  Mesh m;
  m.name = name;
  m.texture = print_texture(seed ^ 0xabcdef);
  const int nu = 40, nv = 20;
  const float ax = float(0.7 + 0.6 * rng.uniform()), ay = float(0.7 + 0.6 * rng.uniform()),
              az = float(0.6 + 0.6 * rng.uniform());
  const float k1 = float(2 + rng.below(3)), k2 = float(2 + rng.below(3)), amp = float(0.08 + 0.12 * rng.uniform());
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      const float th = float(M_PI) * float(j) / float(nv), ph = 2.0f * float(M_PI) * float(i) / float(nu);
      const float rr = r * (1 + amp * std::sin(k1 * ph) * std::sin(k2 * th));
      m.vertices.emplace_back(ax * rr * std::sin(th) * std::cos(ph), ay * rr * std::sin(th) * std::sin(ph),
                              az * r * (1 - std::cos(th)) * (rr / r));
    }
  // z from 0 (bottom pole) up: flip theta so the bottom pole is at z = 0
  for (auto& v : m.vertices) v.z() = 2 * az * r - v.z();
  const float zmin = m.bounds().min().z();
  for (auto& v : m.vertices) v.z() -= zmin;
  const auto row = std::uint32_t(nu + 1);
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const std::uint32_t a = std::uint32_t(j) * row + std::uint32_t(i), b = a + 1, c = a + row, d = c + 1;
      auto uv = [&](int ii, int jj) { return Eigen::Vector2f(float(ii) / nu, float(jj) / nv); };
      m.add_face(a, d, b, uv(i, j), uv(i + 1, j + 1), uv(i + 1, j));
      m.add_face(a, c, d, uv(i, j), uv(i, j + 1), uv(i + 1, j + 1));
    }
  return m;
}

/// The project's own household-like objects: boxes, cans, bottles and mugs of different sizes and prints. The
/// first twelve are named (cereal_box, soup_can, ...); from the 13th on (up to 200) boxes, cans, bottles and mugs
/// of seeded sizes follow in turn (box_13, can_14, ...), so sets of 20 or 50 objects can be rendered.
inline std::vector<Mesh> generated_objects(std::size_t n, std::uint64_t seed = 1) {
  std::vector<Mesh> all;
  all.push_back(make_box("cereal_box", 0.19f, 0.07f, 0.26f, seed * 101 + 1));
  all.push_back(make_can("soup_can", 0.034f, 0.10f, seed * 101 + 2));
  all.push_back(make_bottle("bottle", 0.036f, 0.24f, seed * 101 + 3));
  all.push_back(make_mug("mug", 0.042f, 0.095f, seed * 101 + 4));
  all.push_back(make_box("tea_box", 0.13f, 0.08f, 0.07f, seed * 101 + 5));
  all.push_back(make_can("coffee_tin", 0.052f, 0.14f, seed * 101 + 6));
  all.push_back(make_box("juice_carton", 0.075f, 0.075f, 0.20f, seed * 101 + 7));
  all.push_back(make_bottle("shampoo", 0.03f, 0.18f, seed * 101 + 8));
  all.push_back(make_mug("big_mug", 0.05f, 0.11f, seed * 101 + 9));
  all.push_back(make_box("cracker_box", 0.16f, 0.05f, 0.20f, seed * 101 + 10));
  all.push_back(make_can("tuna_can", 0.045f, 0.045f, seed * 101 + 11));
  all.push_back(make_box("soap_box", 0.09f, 0.055f, 0.035f, seed * 101 + 12));
  // beyond the twelve: boxes, cans, bottles and mugs of seeded sizes, each with its own print
  detail::require(n >= 1 && n <= 200, "generated_objects: between 1 and 200 objects, got ", n);
  for (std::size_t i = all.size(); i < n; ++i) {
    ::c2f::detail::SplitMix64 rng(seed, 0x0b1ec7ull + i);
    auto in = [&](double lo, double hi) { return float(lo + (hi - lo) * rng.uniform()); };
    const std::uint64_t tex = seed * 101 + i + 1;
    const std::string id = std::to_string(i + 1);
    switch (i % 4) {
      case 0:
        all.push_back(make_box("box_" + id, in(0.06, 0.20), in(0.04, 0.10), in(0.05, 0.25), tex));
        break;
      case 1:
        all.push_back(make_can("can_" + id, in(0.03, 0.05), in(0.06, 0.16), tex));
        break;
      case 2:
        all.push_back(make_bottle("bottle_" + id, in(0.025, 0.04), in(0.15, 0.26), tex));
        break;
      default:
        all.push_back(make_mug("mug_" + id, in(0.038, 0.05), in(0.08, 0.11), tex));
        break;
    }
  }
  all.resize(n);
  return all;
}

// ---------------------------------------------------------------------------------------------------
// reading meshes

namespace detail_mesh {
inline void texture_if_missing(Mesh& m, std::uint64_t seed) {
  if (m.texture.texels.empty()) m.texture = print_texture(seed);
  if (m.uvs.size() == m.faces.size()) return;
  // no UVs: a cylindrical projection about the mesh's vertical axis
  const Eigen::AlignedBox3f b = m.bounds();
  const Eigen::Vector3f c = b.center();
  const float hz = std::max(b.sizes().z(), 1e-6f);
  m.uvs.clear();
  for (const auto& f : m.faces) {
    std::array<Eigen::Vector2f, 3> uv;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f p = m.vertices[f[std::size_t(k)]] - c;
      uv[std::size_t(k)] =
          Eigen::Vector2f(float((std::atan2(p.y(), p.x()) + M_PI) / (2 * M_PI)), (p.z() + hz / 2) / hz);
    }
    m.uvs.push_back(uv);
  }
}
inline std::uint64_t name_seed(const std::string& s) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (char ch : s) h = (h ^ std::uint8_t(ch)) * 0x100000001b3ull;
  return h;
}
}  // namespace detail_mesh

/// Reads a Wavefront OBJ (v, vt, f with v, v/vt, v//vn or v/vt/vn corners; polygons fanned). Texture
/// images are not read: every mesh gets a procedural print (over its UVs when it has them).
/// @throws c2f::invalid_argument on a missing file, no faces, or an index out of range
inline Mesh load_obj(const std::string& file, const std::string& name) {
  std::ifstream in(file);
  detail::require(bool(in), "cannot read mesh '", file, "': no such file or unreadable");
  Mesh m;
  m.name = name;
  std::vector<Eigen::Vector2f> vt;
  bool all_uv = true;
  std::string line;
  std::size_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream s(line);
    std::string tag;
    s >> tag;
    if (tag == "v") {
      Eigen::Vector3f v;
      s >> v.x() >> v.y() >> v.z();
      detail::require(bool(s) && v.allFinite(), "mesh '", file, "' line ", line_no, ": bad vertex");
      m.vertices.push_back(v);
    } else if (tag == "vt") {
      Eigen::Vector2f t = Eigen::Vector2f::Zero();  // "vt u" alone is valid OBJ: v = 0
      s >> t.x();
      if (s) s >> t.y();
      vt.push_back(t.allFinite() ? t : Eigen::Vector2f::Zero());
    } else if (tag == "f") {
      std::vector<std::pair<long, long>> corners;
      std::string c;
      while (s >> c) {
        long vi = 0, ti = 0;
        const auto slash = c.find('/');
        try {
          vi = std::stol(c.substr(0, slash));
          if (slash != std::string::npos && slash + 1 < c.size() && c[slash + 1] != '/')
            ti = std::stol(c.substr(slash + 1, c.find('/', slash + 1) - slash - 1));
        } catch (const std::exception&) {
          detail::throw_invalid("mesh '", file, "' line ", line_no, ": bad face corner '", c, "'");
        }
        if (vi < 0) vi += long(m.vertices.size()) + 1;
        if (ti < 0) ti += long(vt.size()) + 1;
        detail::require(vi >= 1 && std::size_t(vi) <= m.vertices.size(), "mesh '", file, "' line ", line_no,
                        ": vertex index ", vi, " out of range");
        corners.emplace_back(vi - 1, ti - 1);
      }
      for (std::size_t k = 2; k < corners.size(); ++k) {
        const std::array<std::size_t, 3> ids{0, k - 1, k};
        std::array<Eigen::Vector2f, 3> uv;
        for (std::size_t q = 0; q < 3; ++q) {
          const long ti = corners[ids[q]].second;
          if (ti >= 0 && std::size_t(ti) < vt.size())
            uv[q] = vt[std::size_t(ti)];
          else
            all_uv = false;
        }
        m.faces.push_back(
            {std::uint32_t(corners[0].first), std::uint32_t(corners[k - 1].first), std::uint32_t(corners[k].first)});
        m.uvs.push_back(uv);
      }
    }
  }
  detail::require(!m.faces.empty(), "mesh '", file, "' has no faces");
  if (!all_uv) m.uvs.clear();
  detail_mesh::texture_if_missing(m, detail_mesh::name_seed(name));
  return m;
}

/// Reads a PLY mesh (ascii or binary_little_endian; vertex x, y, z as float or double; face vertex
/// indices as a list). @throws c2f::invalid_argument on anything else
inline Mesh load_ply(const std::string& file, const std::string& name, bool require_faces = true) {
  // The header checked against the file's size first: no element can claim more records than the file holds.
  const io::PlyHeader header = io::check_ply(file);
  std::ifstream in(file, std::ios::binary);
  detail::require(bool(in), "cannot read mesh '", file, "': no such file or unreadable");
  in.seekg(std::streamoff(header.data_offset));
  const std::string& format = header.format;
  detail::require(format == "ascii" || format == "binary_little_endian", "mesh '", file, "': PLY format '", format,
                  "' is not supported (ascii, binary_little_endian)");
  auto read_bin = [&](const std::string& t) -> double {
    unsigned char b[8] = {};
    in.read(reinterpret_cast<char*>(b), std::streamsize(io::detail::ply_type_size(t)));
    if (t == "float" || t == "float32") {
      float v;
      std::memcpy(&v, b, 4);
      return v;
    }
    if (t == "double" || t == "float64") {
      double v;
      std::memcpy(&v, b, 8);
      return v;
    }
    if (t == "char" || t == "int8") return double(std::int8_t(b[0]));
    if (t == "uchar" || t == "uint8") return double(b[0]);
    if (t == "short" || t == "int16") {
      std::int16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    if (t == "ushort" || t == "uint16") {
      std::uint16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    if (t == "int" || t == "int32") {
      std::int32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    std::uint32_t v;
    std::memcpy(&v, b, 4);
    return v;
  };
  const bool ascii = format == "ascii";
  auto value = [&](const std::string& t) -> double {
    double v = 0;
    if (ascii)
      in >> v;
    else
      v = read_bin(t);
    detail::require(bool(in), "mesh '", file, "' is truncated or malformed");
    return v;
  };
  // a count or an index read as a double: finite, a whole number, in [0, limit)
  auto index = [&](double v, double limit, const char* what) {
    detail::require(std::isfinite(v) && v >= 0 && v < limit && v == std::floor(v), "mesh '", file, "': ", what, " ", v,
                    " out of range");
    return std::size_t(v);
  };
  Mesh m;
  m.name = name;
  std::size_t nv = 0;
  for (const io::PlyElement& e : header.elements) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    if (is_vertex) nv = e.count;
    for (std::size_t i = 0; i < e.count; ++i) {
      Eigen::Vector3f v = Eigen::Vector3f::Zero();
      for (const io::PlyProperty& p : e.properties) {
        if (p.list) {
          const std::size_t n = index(value(p.type), 1e6, "list length");
          std::vector<std::uint32_t> ids;
          for (std::size_t k = 0; k < n; ++k) {
            const double x = value(p.item_type);
            if (is_face && (p.name == "vertex_indices" || p.name == "vertex_index"))
              ids.push_back(std::uint32_t(index(x, double(nv), "face vertex index")));
          }
          for (std::size_t k = 2; k < ids.size(); ++k) m.faces.push_back({ids[0], ids[k - 1], ids[k]});
          continue;
        }
        const double x = value(p.type);
        if (is_vertex && p.name == "x") v.x() = float(x);
        if (is_vertex && p.name == "y") v.y() = float(x);
        if (is_vertex && p.name == "z") v.z() = float(x);
      }
      if (is_vertex) {
        detail::require(v.allFinite(), "mesh '", file, "': vertex ", i, " is not finite");
        m.vertices.push_back(v);
      }
    }
    if (is_vertex) detail::require(m.vertices.size() == nv, "mesh '", file, "' is truncated");
  }
  detail::require(!require_faces || !m.faces.empty(), "mesh '", file, "' has no faces");
  detail::require(!m.vertices.empty(), "mesh '", file, "' has no vertices");
  detail_mesh::texture_if_missing(m, detail_mesh::name_seed(name));
  return m;
}

/// Writes a mesh as ascii PLY (vertices and faces; the model frame of the ground truth).
inline void save_ply(const Mesh& m, const std::string& file) {
  std::ofstream out(file);
  detail::require(bool(out), "cannot write '", file, "'");
  out << "ply\nformat ascii 1.0\ncomment c2f synth: " << m.name << ", metres, model frame of the ground truth\n"
      << "element vertex " << m.vertices.size() << "\nproperty float x\nproperty float y\nproperty float z\n"
      << "element face " << m.faces.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
  out.precision(9);
  for (const auto& v : m.vertices) out << v.x() << ' ' << v.y() << ' ' << v.z() << '\n';
  for (const auto& f : m.faces) out << "3 " << f[0] << ' ' << f[1] << ' ' << f[2] << '\n';
  detail::require(bool(out), "writing '", file, "' failed");
}

/// Reads the meshes of a folder: `NAME.obj` / `NAME.ply`, or `NAME/` folders holding one (as the YCB
/// meshes, `NAME/textured_simple_reoriented.obj`), sorted by name.
/// @throws c2f::invalid_argument when the folder holds no mesh
std::vector<Mesh> load_mesh_folder(const std::string& dir);

}  // namespace c2f::synth
