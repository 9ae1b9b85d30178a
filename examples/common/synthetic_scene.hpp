#pragma once
/// @file
/// Synthetic objects and scenes with exact ground truth for the tests and the demo: boxes and
/// cylinders sampled densely with outward normals, whose keypoints carry descriptors that are a smooth
/// random function of the position on the object (random Fourier features, so nearby points have
/// similar descriptors and other objects' descriptors are unrelated), seen from several training
/// views; scenes place the objects in front of a camera at the origin (z forward), keep what faces
/// the camera, occlude a share of each object, add sensor noise and clutter segments whose
/// descriptors belong to no object.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "c2f/core/pose.hpp"
#include "c2f/core/types.hpp"
#include "c2f/pipeline/recognizer.hpp"

namespace c2f::examples {

/// Three draws of `d` as a vector, each in its own statement (a constructor's arguments are evaluated in an
/// unspecified order: GCC right to left, clang left to right); in GCC's order, z first.
template <class Dist, class Rng>
Eigen::Vector3f draw3(Dist& d, Rng& rng) {
  const float z = d(rng), y = d(rng), x = d(rng);
  return Eigen::Vector3f(x, y, z);
}

struct SyntheticSceneParams {
  std::size_t num_objects = 3;
  std::size_t dense_points = 6000;    ///< dense model points per object
  std::size_t model_keypoints = 600;  ///< keypoints of the trained model per object
  std::size_t views = 8;              ///< training surfaces per object (views around it and from above)
  std::size_t dim = 64;               ///< descriptor length
  float length_scale = 0.02f;         ///< descriptor correlation length on the surface [m]
  float descriptor_noise = 0.08f;     ///< noise per descriptor component
  float sensor_noise = 0.001f;        ///< Gaussian noise on scene points [m]
  double occlusion = 0.4;             ///< share of each object's visible points removed, in [0, 1)
  double clutter = 0.5;               ///< share of scene keypoints that belong to no object, in [0, 1)
  std::size_t scene_keypoints = 150;  ///< keypoints per object in a scene
  std::uint64_t seed = 7;
};

/// One object: its dense model and its descriptor function.
struct SyntheticModel {
  std::string name;
  PointNormalCloud dense;             ///< dense surface, object frame
  Eigen::Matrix3Xf keypoints;         ///< trained keypoints (a subset of a second sampling)
  Eigen::Matrix3Xf keypoint_normals;  ///< their normals
  std::vector<std::size_t> view_of;   ///< training view of each keypoint
  Eigen::MatrixXf W;                  ///< dim x 3 frequencies of the descriptor function
  Eigen::VectorXf b;                  ///< dim phases
};

/// A scene with its segments and the true pose of each object.
struct SyntheticScene {
  std::vector<SceneSegment> segments;          ///< object segments first (segment i shows object i), then clutter
  std::vector<Eigen::Matrix4f> T_scene_model;  ///< true pose of object i
  std::vector<std::size_t> objects;            ///< object id shown by segment i (for the object segments)
};

class SyntheticSceneWorld {
 public:
  explicit SyntheticSceneWorld(const SyntheticSceneParams& p = {}) : p_(p) {
    for (std::size_t o = 0; o < p.num_objects; ++o) models_.push_back(make_model(o));
  }
  const SyntheticSceneParams& params() const { return p_; }
  const std::vector<SyntheticModel>& models() const { return models_; }

  /// The descriptor of the object's surface point p (object frame), with noise drawn from rng.
  template <class Rng>
  void describe(const SyntheticModel& m, const Eigen::Vector3f& p, Rng& rng, float* out) const {
    std::normal_distribution<float> g(0.f, p_.descriptor_noise);
    const Eigen::VectorXf phase = (m.W * p) + m.b;
    for (std::size_t k = 0; k < p_.dim; ++k)  // std::cos: Eigen's vectorised cos warns under GCC 12 + AVX-512
      out[k] = std::cos(phase(Eigen::Index(k))) + (p_.descriptor_noise > 0 ? g(rng) : 0.f);
  }

  /// Adds every object's training views to a builder (one surface per view), in object order.
  void train(FeatureDatabaseBuilder& builder) const {
    std::mt19937_64 rng(p_.seed * 31 + 5);
    for (const SyntheticModel& m : models_) {
      const std::size_t id = builder.add_object(m.name);
      for (std::size_t v = 0; v < p_.views; ++v) {
        std::vector<Eigen::Index> rows;
        for (std::size_t i = 0; i < m.view_of.size(); ++i)
          if (m.view_of[i] == v) rows.push_back(Eigen::Index(i));
        if (rows.empty()) continue;
        PointNormalCloud kp;
        kp.points.resize(3, Eigen::Index(rows.size()));
        kp.normals.resize(3, Eigen::Index(rows.size()));
        DescriptorMatrix d(Eigen::Index(rows.size()), Eigen::Index(p_.dim));
        for (std::size_t k = 0; k < rows.size(); ++k) {
          kp.points.col(Eigen::Index(k)) = m.keypoints.col(rows[k]);
          kp.normals.col(Eigen::Index(k)) = m.keypoint_normals.col(rows[k]);
          describe(m, m.keypoints.col(rows[k]), rng, d.row(Eigen::Index(k)).data());
        }
        builder.add_surface(id, kp, d);
      }
    }
  }

  /// Dense models by object id, for the Recognizer.
  std::vector<PointNormalCloud> dense_models() const {
    std::vector<PointNormalCloud> out;
    for (const auto& m : models_) out.push_back(m.dense);
    return out;
  }

  /// A scene showing `objects` (ids), side by side about 0.9 m in front of the camera, randomly rotated.
  SyntheticScene scene(const std::vector<std::size_t>& objects, std::uint64_t seed) const {
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 3);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    std::normal_distribution<float> g(0.f, 1.f);
    SyntheticScene sc;
    std::size_t object_keypoints = 0;
    for (std::size_t i = 0; i < objects.size(); ++i) {
      const SyntheticModel& m = models_.at(objects[i]);
      const float x = (float(i) - 0.5f * float(objects.size() - 1)) * 0.28f;
      // each draw in its own statement: the order in which a call's arguments are evaluated is unspecified
      // (GCC goes right to left, clang left to right); this is GCC's order, so the data sets stay as they were
      const float az = g(rng), ay = g(rng), ax = g(rng);
      const Eigen::Vector3f axis(ax, ay, az);
      const float tz = g(rng), ty = g(rng), angle = float(M_PI) * u(rng);
      const Eigen::Matrix4f T = make_pose(axis, angle, Eigen::Vector3f(x, 0.02f * ty, 0.9f + 0.05f * tz));
      // a second, independent sampling of the surface, so scene points are not the model's points
      const PointNormalCloud surf = sample_surface(objects[i], p_.dense_points, rng);
      const Eigen::Matrix3Xf P = transform_points(T, surf.points), N = transform_normals(T, surf.normals);
      std::vector<Eigen::Index> vis;
      for (Eigen::Index k = 0; k < P.cols(); ++k) {  // a depth camera samples the image: density ~ cos(view angle)
        const float cosine = N.col(k).dot(-P.col(k)) / P.col(k).norm();
        if (cosine > 0.05f && u(rng) < cosine) vis.push_back(k);
      }
      // occlusion: drop the share of visible points on one side (a random image direction)
      const float phi = 2.f * float(M_PI) * u(rng);
      const Eigen::Vector2f dir(std::cos(phi), std::sin(phi));
      std::vector<std::pair<float, Eigen::Index>> order;
      for (Eigen::Index k : vis) order.push_back({dir.dot(P.col(k).head<2>() / P(2, k)), k});
      std::sort(order.begin(), order.end());
      order.resize(std::size_t(double(order.size()) * (1.0 - p_.occlusion)));
      SceneSegment seg;
      seg.points.resize(3, Eigen::Index(order.size()));
      seg.normals.resize(3, Eigen::Index(order.size()));
      for (std::size_t k = 0; k < order.size(); ++k) {
        seg.points.col(Eigen::Index(k)) = P.col(order[k].second) + p_.sensor_noise * draw3(g, rng);
        seg.normals.col(Eigen::Index(k)) = N.col(order[k].second);
      }
      const std::size_t nk = std::min(p_.scene_keypoints, order.size());
      seg.keypoints.resize(3, Eigen::Index(nk));
      seg.descriptors.resize(Eigen::Index(nk), Eigen::Index(p_.dim));
      for (std::size_t k = 0; k < nk; ++k) {
        const std::size_t j = std::size_t(u(rng) * float(order.size())) % order.size();
        seg.keypoints.col(Eigen::Index(k)) = seg.points.col(Eigen::Index(j));
        describe(m, surf.points.col(order[j].second), rng, seg.descriptors.row(Eigen::Index(k)).data());
      }
      object_keypoints += nk;
      sc.segments.push_back(std::move(seg));
      sc.T_scene_model.push_back(T);
      sc.objects.push_back(objects[i]);
    }
    // clutter: blobs behind and between the objects whose descriptors come from functions of no object
    const std::size_t clutter_keypoints =
        p_.clutter > 0 ? std::size_t(double(object_keypoints) * p_.clutter / (1.0 - p_.clutter)) : 0;
    const std::size_t blobs = std::max<std::size_t>(1, objects.size());
    for (std::size_t c = 0; c < blobs && clutter_keypoints > 0; ++c) {
      SyntheticModel junk = make_model(1000 + seed * 16 + c);
      const Eigen::Matrix4f T = [&] {  // GCC's order of the draws (see above)
        const float angle = float(M_PI) * u(rng);
        return make_pose(draw3(g, rng), angle,
                         Eigen::Vector3f((float(c) + 0.5f - 0.5f * float(blobs)) * 0.28f, -0.2f, 1.1f));
      }();
      const Eigen::Matrix3Xf P = transform_points(T, junk.dense.points), N = transform_normals(T, junk.dense.normals);
      SceneSegment seg;
      std::vector<Eigen::Index> vis;
      for (Eigen::Index k = 0; k < P.cols(); ++k)
        if (N.col(k).dot(-P.col(k)) > 0) vis.push_back(k);
      seg.points.resize(3, Eigen::Index(vis.size()));
      seg.normals.resize(3, Eigen::Index(vis.size()));
      for (std::size_t k = 0; k < vis.size(); ++k) {
        seg.points.col(Eigen::Index(k)) = P.col(vis[k]);
        seg.normals.col(Eigen::Index(k)) = N.col(vis[k]);
      }
      const std::size_t nk = clutter_keypoints / blobs;
      seg.keypoints.resize(3, Eigen::Index(nk));
      seg.descriptors.resize(Eigen::Index(nk), Eigen::Index(p_.dim));
      for (std::size_t k = 0; k < nk; ++k) {
        const std::size_t j = std::size_t(u(rng) * float(vis.size())) % vis.size();
        seg.keypoints.col(Eigen::Index(k)) = seg.points.col(Eigen::Index(j));
        describe(junk, junk.dense.points.col(vis[j]), rng, seg.descriptors.row(Eigen::Index(k)).data());
      }
      sc.segments.push_back(std::move(seg));
    }
    return sc;
  }

 private:
  // Shape of object o: even ids are boxes, odd ids cylinders, clutter (ids >= 1000) ellipsoids;
  // sizes from the object's seed.
  enum class Kind { box, cylinder, ellipsoid };
  struct Shape {
    Kind kind = Kind::box;
    Eigen::Vector3f half = Eigen::Vector3f::Constant(0.05f);  // box half sizes, or (r, r, h/2) for a cylinder
  };
  Shape shape(std::size_t o) const {
    std::mt19937_64 rng(p_.seed * 1000003 + o * 7919 + 1);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    Shape s;
    s.kind = o >= 1000 ? Kind::ellipsoid : (o % 2 == 0 ? Kind::box : Kind::cylinder);
    if (s.kind == Kind::ellipsoid) {
      const Eigen::Vector3f d = draw3(u, rng);  // GCC's order of the draws (see draw3)
      s.half = Eigen::Vector3f(0.03f + 0.04f * d.x(), 0.03f + 0.04f * d.y(), 0.03f + 0.04f * d.z());
    } else if (s.kind == Kind::box) {
      const Eigen::Vector3f d = draw3(u, rng);
      s.half = Eigen::Vector3f(0.03f + 0.04f * d.x(), 0.03f + 0.04f * d.y(), 0.04f + 0.04f * d.z());
    } else {
      const float r = 0.03f + 0.02f * u(rng);
      s.half = Eigen::Vector3f(r, r, 0.05f + 0.04f * u(rng));
    }
    return s;
  }

  template <class Rng>
  PointNormalCloud sample_surface(std::size_t o, std::size_t n, Rng& rng) const {
    const Shape s = shape(o);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    PointNormalCloud c;
    c.points.resize(3, Eigen::Index(n));
    c.normals.resize(3, Eigen::Index(n));
    const Eigen::Vector3f h = s.half;
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::Vector3f p, nn;
      if (s.kind == Kind::ellipsoid) {  // a direction, stretched (not area-uniform; clutter needs no more)
        Eigen::Vector3f d;
        do d = 2 * draw3(u, rng) - Eigen::Vector3f::Ones();
        while (d.squaredNorm() > 1 || d.squaredNorm() < 1e-4f);
        d.normalize();
        p = d.cwiseProduct(h);
        nn = d.cwiseQuotient(h).normalized();
      } else if (s.kind == Kind::box) {
        const float a[3] = {4 * h.y() * h.z(), 4 * h.x() * h.z(), 4 * h.x() * h.y()};  // face areas per axis
        float r = u(rng) * (a[0] + a[1] + a[2]);
        const int axis = r < a[0] ? 0 : (r < a[0] + a[1] ? 1 : 2);
        const float sign = u(rng) < 0.5f ? -1.f : 1.f;
        p = (2 * draw3(u, rng) - Eigen::Vector3f::Ones()).cwiseProduct(h);
        p(axis) = sign * h(axis);
        nn = Eigen::Vector3f::Zero();
        nn(axis) = sign;
      } else {
        const float r = h.x(), hz = h.z();
        const float side = 2 * float(M_PI) * r * 2 * hz, cap = float(M_PI) * r * r;
        const float t = u(rng) * (side + 2 * cap);
        if (t < side) {
          const float phi = 2 * float(M_PI) * u(rng);
          p = Eigen::Vector3f(r * std::cos(phi), r * std::sin(phi), (2 * u(rng) - 1) * hz);
          nn = Eigen::Vector3f(std::cos(phi), std::sin(phi), 0);
        } else {
          const float rr = r * std::sqrt(u(rng)), phi = 2 * float(M_PI) * u(rng);
          const float sign = t < side + cap ? 1.f : -1.f;
          p = Eigen::Vector3f(rr * std::cos(phi), rr * std::sin(phi), sign * hz);
          nn = Eigen::Vector3f(0, 0, sign);
        }
      }
      c.points.col(Eigen::Index(i)) = p;
      c.normals.col(Eigen::Index(i)) = nn;
    }
    return c;
  }

  SyntheticModel make_model(std::size_t o) const {
    std::mt19937_64 rng(p_.seed * 0x2545F4914F6CDD1Dull + o * 104729 + 11);
    std::normal_distribution<float> g(0.f, 1.f);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    SyntheticModel m;
    m.name = (o >= 1000 ? "clutter_" : (o % 2 == 0 ? "box_" : "cylinder_")) + std::to_string(o);
    m.dense = sample_surface(o, p_.dense_points, rng);
    const PointNormalCloud kp = sample_surface(o, p_.model_keypoints, rng);
    m.keypoints = kp.points;
    m.keypoint_normals = kp.normals;
    m.W.resize(Eigen::Index(p_.dim), 3);
    m.b.resize(Eigen::Index(p_.dim));
    for (Eigen::Index k = 0; k < m.W.rows(); ++k) {
      m.W.row(k) = draw3(g, rng).transpose() / p_.length_scale;
      m.b(k) = 2 * float(M_PI) * u(rng);
    }
    // views: around the object at 45-degree steps and one from above; a keypoint goes to the view
    // that faces its normal most
    std::vector<Eigen::Vector3f> dirs;
    for (std::size_t v = 0; v + 1 < std::max<std::size_t>(2, p_.views); ++v) {
      const float a = 2 * float(M_PI) * float(v) / float(std::max<std::size_t>(1, p_.views - 1));
      dirs.push_back(Eigen::Vector3f(std::cos(a), std::sin(a), 0.3f).normalized());
    }
    dirs.push_back(Eigen::Vector3f(0, 0, 1));
    m.view_of.resize(std::size_t(kp.points.cols()));
    for (Eigen::Index i = 0; i < kp.points.cols(); ++i) {
      std::size_t best = 0;
      for (std::size_t v = 1; v < dirs.size(); ++v)
        if (dirs[v].dot(kp.normals.col(i)) > dirs[best].dot(kp.normals.col(i))) best = v;
      m.view_of[std::size_t(i)] = best;
    }
    return m;
  }

  SyntheticSceneParams p_;
  std::vector<SyntheticModel> models_;
};

}  // namespace c2f::examples
