#pragma once
/// @file
/// Pose hypotheses from point pair features (Drost, Ulrich, Navab and Ilic, "Model Globally, Match Locally:
/// Efficient and Robust 3D Object Recognition", CVPR 2010). Every pair of oriented points (m1, n1), (m2, n2)
/// of the model gets the feature F = (|d|, angle(n1, d), angle(n2, d), angle(n1, n2)), d = m2 - m1 (Eq. 1),
/// quantised and stored with the angle alpha_m that turns the pair, once m1 is moved to the origin and n1
/// onto the x axis, into the half-plane y > 0, z = 0 (Section 3.3). A scene reference point s_r paired with
/// every scene point near it looks its features up; each model pair found votes for (m_r, alpha = alpha_m -
/// alpha_s) in an accumulator over the model points and the angle (Section 3.4): the peak is a pose,
/// T_scene_model = T_s^-1 R_x(alpha) T_m (Eq. 2). Poses of all reference points are clustered by
/// translation and rotation, and the clusters with the most votes are the hypotheses (Section 3.5).
///
/// It needs no descriptor that repeats between training and scene, only points with normals: the pose
/// hypotheses of c2f for objects whose surfaces (planes, cylinders) look alike everywhere to a local
/// descriptor, such as colourless box and can models seen by a noisy depth sensor.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <numeric>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/sampling.hpp"
#include "c2f/core/types.hpp"

namespace c2f {

/// The largest distance between two points, approximately: the farthest point from the farthest point from
/// the bounding box's centre, three times over (exact for boxes and most convex shapes, never more than ~15%
/// short) [m]. 0 for fewer than two points.
inline double approximate_diameter(const Eigen::Matrix3Xf& points) {
  if (points.cols() < 2) return 0.0;
  const Eigen::Vector3f centre = 0.5f * (points.rowwise().minCoeff() + points.rowwise().maxCoeff());
  Eigen::Index a = 0;
  (points.colwise() - centre).colwise().squaredNorm().maxCoeff(&a);
  double diameter = 0.0;
  for (int it = 0; it < 3; ++it) {
    Eigen::Index b = 0;
    diameter =
        std::max(diameter, double(std::sqrt((points.colwise() - points.col(a)).colwise().squaredNorm().maxCoeff(&b))));
    a = b;
  }
  return diameter;
}

/// Parameters of PpfModel and ppf_hypotheses().
struct PpfParams {
  /// Sampling distance of model and scene points, and the distance step of the feature, as a share of the
  /// model's diameter (Drost's tau_d, 0.05 there).
  double sampling_ratio = 0.05;
  std::size_t angle_steps = 30;      ///< steps of the three feature angles and of alpha over 2 pi (12 degrees)
  std::size_t reference_step = 2;    ///< every n-th sampled scene point is a reference point (Drost: 5)
  std::size_t max_hypotheses = 3;    ///< clusters returned at most, most votes first
  double cluster_rotation = 0.35;    ///< poses within this rotation [rad] (20 degrees) ...
  double cluster_translation = 0.1;  ///< ... and this share of the diameter form one cluster
  std::size_t min_votes = 3;         ///< a reference point's peak needs at least this many votes to give a pose
};

/// One pose hypothesis: the pose and the votes of its cluster.
struct PpfHypothesis {
  Eigen::Matrix4f T_scene_model = Eigen::Matrix4f::Identity();  ///< model -> scene
  double votes = 0.0;                                           ///< summed peak votes of the cluster
};

namespace detail {

/// The rotation that turns n onto +x by the smallest angle: the quaternion (1 + c, n x x) normalised, c = n . x,
/// with 1 + c from the other two components where it would cancel (c < 0), so that normals close to -x turn
/// accurately too; n exactly -x turns half a turn about z. Eigen's Quaternion::FromTwoVectors would instantiate a
/// 2 x 3 JacobiSVD for the opposite case, which every translation unit that includes this header compiles.
inline Eigen::Quaternionf rotation_onto_x(const Eigen::Vector3f& n) {
  const Eigen::Vector3f v = n.normalized();
  const float c = v.x();
  const float yz2 = v.y() * v.y() + v.z() * v.z();
  const Eigen::Quaternionf q(c >= 0.0f ? 1.0f + c : yz2 / (1.0f - c), 0.0f, v.z(), -v.y());  // (w, x, y, z)
  if (q.squaredNorm() < 1e-30f) return Eigen::Quaternionf(0.0f, 0.0f, 0.0f, 1.0f);
  return q.normalized();
}

/// The rigid transform that moves p to the origin and turns n onto +x.
inline Eigen::Isometry3f ppf_frame(const Eigen::Vector3f& p, const Eigen::Vector3f& n) {
  const Eigen::Quaternionf q = rotation_onto_x(n);
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.linear() = q.toRotationMatrix();
  T.translation() = -(T.linear() * p);
  return T;
}

/// The angle about +x that brings a point (in a ppf_frame) into the half-plane y > 0, z = 0.
inline float ppf_alpha(const Eigen::Vector3f& q) { return std::atan2(-q.z(), q.y()); }

inline float angle_between(const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

}  // namespace detail

/// The point pair features of one model, hashed for lookup (built once per object).
class PpfModel {
 public:
  PpfModel() = default;

  /// @param points   3 x N model points [m] with `normals` (unit), model frame
  /// @param diameter the model's diameter [m] (> 0): sets the sampling distance and the pair range
  /// @throws c2f::invalid_argument on mismatched sizes, NaN, a diameter <= 0 or parameters out of range
  PpfModel(const Eigen::Matrix3Xf& points, const Eigen::Matrix3Xf& normals, double diameter,
           const PpfParams& params = {})
      : params_(params), diameter_(diameter) {
    const char* fn = "PpfModel: ";
    detail::require(points.cols() == normals.cols() && points.cols() > 0, fn, "points has ", points.cols(),
                    " columns but normals has ", normals.cols());
    detail::require(points.allFinite() && normals.allFinite(), fn, "a point or normal is NaN or infinite");
    detail::require(diameter > 0.0 && std::isfinite(diameter), fn, "the diameter must be > 0 [m]");
    check_params(params);
    step_ = float(params.sampling_ratio * diameter);
    const std::vector<std::size_t> kept = uniform_sample(points, step_);
    points_.resize(3, Eigen::Index(kept.size()));
    normals_.resize(3, Eigen::Index(kept.size()));
    for (std::size_t k = 0; k < kept.size(); ++k) {
      points_.col(Eigen::Index(k)) = points.col(Eigen::Index(kept[k]));
      normals_.col(Eigen::Index(k)) = normals.col(Eigen::Index(kept[k])).normalized();
    }
    const std::size_t n = kept.size();
    make_frames();
    std::vector<Entry> entries;
    entries.reserve(n * (n - 1));
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = 0; j < n; ++j) {
        if (i == j) continue;
        const std::uint64_t key = feature_key(points_.col(Eigen::Index(i)), normals_.col(Eigen::Index(i)),
                                              points_.col(Eigen::Index(j)), normals_.col(Eigen::Index(j)));
        if (key == no_key) continue;
        const float alpha = detail::ppf_alpha(frames_[i] * Eigen::Vector3f(points_.col(Eigen::Index(j))));
        entries.push_back({key, std::uint32_t(i), alpha});
      }
    sort_by_key(entries);
    own(std::move(entries));
  }

  /// One model pair: its quantised feature, the pair's reference point (into sampled_points()) and alpha_m [rad].
  struct Entry {
    std::uint64_t key;
    std::uint32_t ref;
    float alpha;
  };

  /// A model from the parts of one made before by the other constructor (e.g. stored with a database at training):
  /// sampled_points(), sampled_normals() and entries() of a model of `diameter` made with `params`' sampling_ratio
  /// and angle_steps (the other fields, which only the scene side reads, may differ).
  /// @throws c2f::invalid_argument on parts that cannot be such a model (sizes, NaN, keys out of order, a reference
  ///         point or an angle out of range) or parameters out of range
  PpfModel(const PpfParams& params, double diameter, Eigen::Matrix3Xf sampled_points, Eigen::Matrix3Xf sampled_normals,
           std::vector<Entry> entries)
      : diameter_(diameter), points_(std::move(sampled_points)), normals_(std::move(sampled_normals)) {
    own(std::move(entries));
    check_parts(params);
  }
  /// As the constructor above, over `count` pairs at `entries` that `owner` keeps (e.g. a mapped database file): the
  /// model keeps `owner` and reads them there, not a copy. `entries` must be aligned for Entry.
  PpfModel(const PpfParams& params, double diameter, Eigen::Matrix3Xf sampled_points, Eigen::Matrix3Xf sampled_normals,
           const Entry* entries, std::size_t count, std::shared_ptr<const void> owner)
      : diameter_(diameter), points_(std::move(sampled_points)), normals_(std::move(sampled_normals)) {
    detail::require(owner != nullptr && (count == 0 || entries != nullptr) &&
                        reinterpret_cast<std::uintptr_t>(entries) % alignof(Entry) == 0,
                    "PpfModel: pairs in place need their owner and Entry's alignment");
    entries_ = std::shared_ptr<const Entry>(std::move(owner), entries);
    num_entries_ = count;
    check_parts(params);
  }

  /// Takes `params` for the scene side (hypotheses()); false, changing nothing, when their sampling_ratio or
  /// angle_steps differ from the table's, which would need another table.
  /// @throws c2f::invalid_argument on parameters out of range
  bool retune(const PpfParams& params) {
    check_params(params);
    if (step_ > 0.0f && (params.sampling_ratio != params_.sampling_ratio || params.angle_steps != params_.angle_steps))
      return false;
    params_ = params;
    step_ = float(params.sampling_ratio * diameter_);
    return true;
  }

  const Eigen::Matrix3Xf& sampled_points() const { return points_; }    ///< the model's sampled points [m]
  const Eigen::Matrix3Xf& sampled_normals() const { return normals_; }  ///< their unit normals
  const Entry* entries() const { return entries_.get(); }  ///< every pair (num_pairs()), grouped by key ascending

  std::size_t size() const { return std::size_t(points_.cols()); }  ///< sampled model points
  std::size_t num_pairs() const { return num_entries_; }
  double diameter() const { return diameter_; }
  float step() const { return step_; }  ///< sampling distance [m]
  const PpfParams& params() const { return params_; }

  /// Pose hypotheses of this model in a scene region (points with unit normals, scene frame), best first.
  /// Reference points are every reference_step-th point of the region sampled at step(); each is paired with
  /// every sampled point of the region within the diameter. Thread-safe.
  /// @throws c2f::invalid_argument on mismatched sizes or NaN
  std::vector<PpfHypothesis> hypotheses(const Eigen::Matrix3Xf& scene_points,
                                        const Eigen::Matrix3Xf& scene_normals) const {
    const char* fn = "PpfModel::hypotheses: ";
    detail::require(scene_points.cols() == scene_normals.cols(), fn, "points has ", scene_points.cols(),
                    " columns but normals has ", scene_normals.cols());
    detail::require(scene_points.allFinite() && scene_normals.allFinite(), fn, "a point or normal is NaN or infinite");
    if (num_entries_ == 0 || scene_points.cols() < 2) return {};
    const Entry *first = entries_.get(), *last = first + num_entries_;
    const std::vector<std::size_t> kept = uniform_sample(scene_points, step_);
    const std::size_t ns = kept.size(), nm = size(), na = params_.angle_steps;
    const float max_d = float(diameter_), two_pi = float(2.0 * M_PI);
    std::vector<std::uint32_t> acc(nm * na);
    Eigen::Matrix3Xf unit(3, Eigen::Index(ns));  // the sampled points' normals, normalised once
    for (std::size_t i = 0; i < ns; ++i)
      unit.col(Eigen::Index(i)) = scene_normals.col(Eigen::Index(kept[i])).normalized();
    std::vector<Pose> poses;
    for (std::size_t r = 0; r < ns; r += params_.reference_step) {
      const Eigen::Vector3f sr = scene_points.col(Eigen::Index(kept[r]));
      const Eigen::Vector3f nr = unit.col(Eigen::Index(r));
      const Eigen::Isometry3f Ts = detail::ppf_frame(sr, nr);
      std::fill(acc.begin(), acc.end(), 0u);
      for (std::size_t i = 0; i < ns; ++i) {
        if (i == r) continue;
        const Eigen::Vector3f si = scene_points.col(Eigen::Index(kept[i]));
        if ((si - sr).squaredNorm() > max_d * max_d) continue;
        const std::uint64_t key = feature_key(sr, nr, si, unit.col(Eigen::Index(i)));
        if (key == no_key) continue;
        const Entry* lo = std::lower_bound(first, last, key, [](const Entry& e, std::uint64_t k) { return e.key < k; });
        if (lo == last || lo->key != key) continue;  // no model pair like it: no vote, no angle
        const float alpha_s = detail::ppf_alpha(Ts * si);
        for (; lo != last && lo->key == key; ++lo) {
          float a = lo->alpha - alpha_s;
          a -= two_pi * std::floor(a / two_pi);
          const std::size_t bin = std::min(na - 1, std::size_t(a / two_pi * float(na)));
          ++acc[std::size_t(lo->ref) * na + bin];
        }
      }
      const auto best = std::max_element(acc.begin(), acc.end());
      if (*best < params_.min_votes) continue;
      const std::size_t mr = std::size_t(best - acc.begin()) / na, bin = std::size_t(best - acc.begin()) % na;
      const float alpha = (float(bin) + 0.5f) * two_pi / float(na);
      const Eigen::Isometry3f T = Ts.inverse() * Eigen::AngleAxisf(alpha, Eigen::Vector3f::UnitX()) * frames_[mr];
      poses.push_back({T, *best});
    }
    return clusters(poses);
  }

 private:
  /// One reference point's pose and the votes of its peak.
  struct Pose {
    Eigen::Isometry3f T;
    std::uint32_t votes;
  };
  /// The hypotheses: clusters of the poses, strongest first (Section 3.5): a pose joins the first cluster whose seed
  /// it is near. The sorts go through indices: std::stable_sort's buffer would not be aligned for Eigen's
  /// fixed-size types.
  std::vector<PpfHypothesis> clusters(const std::vector<Pose>& poses) const {
    std::vector<std::size_t> order(poses.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return poses[a].votes > poses[b].votes; });
    std::vector<std::size_t> seeds;  // into poses
    std::vector<double> votes;       // per cluster
    const double max_t = params_.cluster_translation * diameter_;
    for (std::size_t o : order) {
      const Pose& p = poses[o];
      bool joined = false;
      for (std::size_t c = 0; c < seeds.size() && !joined; ++c) {
        const Eigen::Isometry3f& seed = poses[seeds[c]].T;
        const double dt = double((p.T.translation() - seed.translation()).norm());
        const double dr = double(Eigen::AngleAxisf(Eigen::Matrix3f(seed.linear().transpose() * p.T.linear())).angle());
        if (dt <= max_t && std::min(dr, 2.0 * M_PI - dr) <= params_.cluster_rotation) {
          votes[c] += p.votes;
          joined = true;
        }
      }
      if (!joined) seeds.push_back(o), votes.push_back(double(p.votes));
    }
    std::vector<std::size_t> best(seeds.size());
    std::iota(best.begin(), best.end(), std::size_t{0});
    std::stable_sort(best.begin(), best.end(), [&](std::size_t a, std::size_t b) { return votes[a] > votes[b]; });
    std::vector<PpfHypothesis> out;
    for (std::size_t c = 0; c < best.size() && c < params_.max_hypotheses; ++c)
      out.push_back({poses[seeds[best[c]]].T.matrix(), votes[best[c]]});
    return out;
  }
  /// The parts' checks and the frames (the constructors from parts); sets the parameters.
  void check_parts(const PpfParams& params) {
    const char* fn = "PpfModel: ";
    detail::require(diameter_ > 0.0 && std::isfinite(diameter_), fn, "the diameter must be > 0 [m]");
    retune(params);  // checks the parameters, sets step_
    const std::size_t n = size();
    detail::require(normals_.cols() == points_.cols() && n > 0 && points_.allFinite() && normals_.allFinite(), fn,
                    "sampled points and normals of other sizes, none, or NaN");
    const Entry* e = entries_.get();
    for (std::size_t i = 0; i < num_entries_; ++i)
      detail::require(e[i].ref < n && std::abs(e[i].alpha) <= 3.2f && (i == 0 || e[i - 1].key <= e[i].key), fn, "pair ",
                      i, " is out of range or out of order");
    make_frames();
  }
  /// Each sampled point's ppf_frame.
  void make_frames() {
    frames_.resize(size());
    for (std::size_t i = 0; i < size(); ++i)
      frames_[i] = detail::ppf_frame(points_.col(Eigen::Index(i)), normals_.col(Eigen::Index(i)));
  }
  /// The pairs, held by the model (copies of it share them: they never change).
  void own(std::vector<Entry> entries) {
    auto held = std::make_shared<const std::vector<Entry>>(std::move(entries));
    num_entries_ = held->size();
    entries_ = std::shared_ptr<const Entry>(held, held->data());
  }

  static constexpr std::uint64_t no_key = ~std::uint64_t{0};
  // Eq. 1, quantised: distance in steps of step_, angles in angle_steps over pi
  std::uint64_t feature_key(const Eigen::Vector3f& p1, const Eigen::Vector3f& n1, const Eigen::Vector3f& p2,
                            const Eigen::Vector3f& n2) const {
    const Eigen::Vector3f d = p2 - p1;
    const float len = d.norm();
    if (!(len > 1e-9f) || len > float(diameter_)) return no_key;
    const Eigen::Vector3f u = d / len;
    const float a = float(M_PI) / float(params_.angle_steps);
    auto q = [&](float angle) { return std::uint64_t(std::min<float>(float(params_.angle_steps - 1), angle / a)); };
    const std::uint64_t f1 = std::uint64_t(len / step_);
    const std::uint64_t f2 = q(detail::angle_between(n1, u)), f3 = q(detail::angle_between(n2, u)),
                        f4 = q(detail::angle_between(n1, n2));
    const std::uint64_t s = params_.angle_steps;
    return ((f1 * s + f2) * s + f3) * s + f4;
  }
  static void check_params(const PpfParams& params) {
    const char* fn = "PpfModel: ";
    detail::require(params.sampling_ratio > 0.0 && params.sampling_ratio <= 1.0, fn,
                    "sampling_ratio must be in (0, 1]");
    detail::require(params.angle_steps >= 4 && params.angle_steps <= 180, fn, "angle_steps must be in [4, 180]");
    detail::require(params.reference_step >= 1, fn, "reference_step must be >= 1");
  }
  /// Groups the entries by key, keeping the order they were made in (reference point, then partner) within a
  /// key: a counting sort over the key range ((1 / sampling_ratio + 1) x angle_steps^3 keys) where it is small,
  /// else a stable sort. A lookup only counts the votes of a key's entries, so their order within it is free.
  void sort_by_key(std::vector<Entry>& entries) const {
    const double s = double(params_.angle_steps);
    const double keys = (std::floor(diameter_ / double(step_)) + 2.0) * s * s * s;  // f1 <= diameter / step
    const bool small =
        keys <= double(std::max<std::size_t>(std::size_t(1) << 22, 4 * entries.size())) &&
        std::all_of(entries.begin(), entries.end(), [&](const Entry& e) { return double(e.key) < keys; });
    if (!small) {
      std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.key < b.key; });
      return;
    }
    std::vector<std::uint32_t> start(std::size_t(keys) + 1, 0);
    for (const Entry& e : entries) ++start[std::size_t(e.key) + 1];
    for (std::size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
    std::vector<Entry> sorted(entries.size());
    for (const Entry& e : entries) sorted[start[std::size_t(e.key)]++] = e;
    entries.swap(sorted);
  }
  PpfParams params_;
  double diameter_ = 0.0;
  float step_ = 0.0f;
  Eigen::Matrix3Xf points_, normals_;
  std::vector<Eigen::Isometry3f> frames_;
  std::shared_ptr<const Entry> entries_;  // num_entries_ pairs: the model's own (own()), or in place with their owner
  std::size_t num_entries_ = 0;
};

}  // namespace c2f
