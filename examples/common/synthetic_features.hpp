#pragma once
/// @file
/// Synthetic sparse feature models for the demo, the tests and the benchmarks: objects on a
/// turntable, seen from 37 views, whose keypoints carry SHOT-like descriptors (non-negative,
/// unit L2, clustered around a vocabulary of local shapes shared by all objects, as real SHOT
/// descriptors are). Every object is generated from its own seed, so the first M objects of a
/// larger world are the same M objects.

#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "c2f/core/types.hpp"

namespace c2f::examples {

struct SyntheticFeatureParams {
  std::size_t num_objects = 10;
  std::size_t surfaces_per_object = 37;     ///< training views on a turntable
  std::size_t prototypes_per_object = 300;  ///< distinct keypoints around each object
  double visible_half_angle = M_PI / 3;     ///< a view sees keypoints within this angle [rad] (1/3 of them)
  std::size_t dim = 352;                    ///< descriptor length (SHOT: 352)
  std::size_t vocabulary = 256;             ///< local-shape clusters shared by all objects
  float object_spread = 0.35f;              ///< distance of a keypoint's descriptor from its cluster centre
  float view_noise = 0.25f;  ///< distance of a training descriptor from its keypoint's (SHOT-like: true matches at sq.
                             ///< distance ~0.1-0.2)
  std::uint64_t seed = 1;
};

/// One object: keypoints on a cylinder (radius 5 cm), their descriptors, and its training views.
struct SyntheticObject {
  std::string name;
  Eigen::Matrix3Xf points, normals;                ///< keypoints and outward normals [m], object frame
  std::vector<double> angle;                       ///< azimuth of each keypoint [rad]
  std::vector<std::size_t> word;                   ///< vocabulary word of each keypoint
  DescriptorMatrix prototypes;                     ///< noise-free descriptor of each keypoint
  std::vector<std::vector<std::size_t>> views;     ///< keypoints seen by each training view
  std::vector<DescriptorMatrix> view_descriptors;  ///< noisy descriptors of each view's keypoints
};

class SyntheticFeatureWorld {
 public:
  explicit SyntheticFeatureWorld(const SyntheticFeatureParams& p) : p_(p) {
    std::mt19937_64 rng(p.seed * 0x9E3779B97F4A7C15ull + 17);
    vocab_.resize(Eigen::Index(p.vocabulary), Eigen::Index(p.dim));
    for (Eigen::Index v = 0; v < vocab_.rows(); ++v) {
      for (Eigen::Index j = 0; j < vocab_.cols(); ++j) vocab_(v, j) = std::max(0.f, gauss(rng));
      vocab_.row(v).normalize();
    }
    for (std::size_t o = 0; o < p.num_objects; ++o) objects_.push_back(make_object(o));
  }

  const SyntheticFeatureParams& params() const { return p_; }
  const std::vector<SyntheticObject>& objects() const { return objects_; }

  /// A segment's sparse model: `n` descriptors of object `object` seen from azimuth `view_angle`,
  /// with `noise` on each, and a share `clutter` of descriptors from no object at all.
  DescriptorMatrix query(std::size_t object, double view_angle, std::size_t n, float noise, float clutter,
                         std::uint64_t seed, std::vector<std::size_t>* keypoint_of = nullptr) const {
    std::mt19937_64 rng(seed * 0x2545F4914F6CDD1Dull + object);
    const SyntheticObject& ob = objects_[object];
    const std::vector<std::size_t> visible = visible_from(ob, view_angle);
    std::uniform_int_distribution<std::size_t> pick(0, visible.size() - 1), word(0, p_.vocabulary - 1);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    DescriptorMatrix q(Eigen::Index(n), Eigen::Index(p_.dim));
    if (keypoint_of) keypoint_of->assign(n, invalid_index);
    for (std::size_t i = 0; i < n; ++i) {
      if (u(rng) < clutter) {
        const std::size_t w = word(rng);
        perturb(vocab_.row(Eigen::Index(w)).data(), p_.object_spread, rng, q.row(Eigen::Index(i)).data());
      } else {
        const std::size_t k = visible[pick(rng)];
        perturb(ob.prototypes.row(Eigen::Index(k)).data(), noise, rng, q.row(Eigen::Index(i)).data());
        if (keypoint_of) (*keypoint_of)[i] = k;
      }
    }
    return q;
  }

  std::vector<std::size_t> visible_from(const SyntheticObject& ob, double view_angle) const {
    std::vector<std::size_t> v;
    for (std::size_t k = 0; k < ob.angle.size(); ++k) {
      const double d = std::remainder(ob.angle[k] - view_angle, 2 * M_PI);
      if (std::abs(d) < p_.visible_half_angle) v.push_back(k);
    }
    return v;
  }

 private:
  static float gauss(std::mt19937_64& rng) {  // Box-Muller: the same numbers on every standard library
    const double u1 = (double(rng() >> 11) + 1.0) * 0x1.0p-53, u2 = double(rng() >> 11) * 0x1.0p-53;
    return float(std::sqrt(-2.0 * std::log(u1)) * std::cos(2 * M_PI * u2));
  }

  /// out = normalise(max(0, in + sigma * g / sqrt(dim))): a descriptor at distance ~sigma from `in`.
  void perturb(const float* in, float sigma, std::mt19937_64& rng, float* out) const {
    const float s = sigma / std::sqrt(float(p_.dim));
    double norm = 0;
    for (std::size_t j = 0; j < p_.dim; ++j) {
      out[j] = std::max(0.f, in[j] + s * gauss(rng));
      norm += double(out[j]) * out[j];
    }
    const float inv = norm > 0 ? float(1.0 / std::sqrt(norm)) : 0.f;
    for (std::size_t j = 0; j < p_.dim; ++j) out[j] *= inv;
  }

  SyntheticObject make_object(std::size_t o) const {
    std::mt19937_64 rng((p_.seed + 1) * 1000003ull + o);
    std::uniform_real_distribution<double> az(0, 2 * M_PI), h(0.0, 0.2);
    std::uniform_int_distribution<std::size_t> word(0, p_.vocabulary - 1);
    SyntheticObject ob;
    ob.name = "object_" + std::to_string(o);
    const std::size_t n = p_.prototypes_per_object;
    ob.points.resize(3, Eigen::Index(n));
    ob.normals.resize(3, Eigen::Index(n));
    ob.prototypes.resize(Eigen::Index(n), Eigen::Index(p_.dim));
    for (std::size_t k = 0; k < n; ++k) {
      const double a = az(rng);
      ob.angle.push_back(a);
      ob.normals.col(Eigen::Index(k)) = Eigen::Vector3f(float(std::cos(a)), float(std::sin(a)), 0.f);
      ob.points.col(Eigen::Index(k)) = 0.05f * ob.normals.col(Eigen::Index(k)) + Eigen::Vector3f(0, 0, float(h(rng)));
      ob.word.push_back(word(rng));
      perturb(vocab_.row(Eigen::Index(ob.word.back())).data(), p_.object_spread, rng,
              ob.prototypes.row(Eigen::Index(k)).data());
    }
    for (std::size_t s = 0; s < p_.surfaces_per_object; ++s) {
      ob.views.push_back(visible_from(ob, 2 * M_PI * double(s) / double(p_.surfaces_per_object)));
      const auto& vis = ob.views.back();
      DescriptorMatrix d(Eigen::Index(vis.size()), Eigen::Index(p_.dim));
      for (std::size_t i = 0; i < vis.size(); ++i)
        perturb(ob.prototypes.row(Eigen::Index(vis[i])).data(), p_.view_noise, rng, d.row(Eigen::Index(i)).data());
      ob.view_descriptors.push_back(std::move(d));
    }
    return ob;
  }

  SyntheticFeatureParams p_;
  DescriptorMatrix vocab_;
  std::vector<SyntheticObject> objects_;
};

}  // namespace c2f::examples

#include "c2f/search/feature_database.hpp"

namespace c2f::examples {

/// Adds the first `max_objects` objects of the world (all by default), one surface per training
/// view (keypoints with normals).
inline void add_to_builder(const SyntheticFeatureWorld& world, FeatureDatabaseBuilder& builder,
                           std::size_t max_objects = invalid_index) {
  for (std::size_t o = 0; o < std::min(max_objects, world.objects().size()); ++o) {
    const SyntheticObject& ob = world.objects()[o];
    const std::size_t id = builder.add_object(ob.name);
    for (std::size_t s = 0; s < ob.views.size(); ++s) {
      PointNormalCloud kp;
      kp.points.resize(3, Eigen::Index(ob.views[s].size()));
      kp.normals.resize(3, Eigen::Index(ob.views[s].size()));
      for (std::size_t i = 0; i < ob.views[s].size(); ++i) {
        kp.points.col(Eigen::Index(i)) = ob.points.col(Eigen::Index(ob.views[s][i]));
        kp.normals.col(Eigen::Index(i)) = ob.normals.col(Eigen::Index(ob.views[s][i]));
      }
      builder.add_surface(id, kp, ob.view_descriptors[s]);
    }
  }
}

}  // namespace c2f::examples
