#pragma once
/// @file
/// Scene consistency (Section 3.3) and non-maximum suppression of duplicate hypotheses.
/// Two hypotheses whose posed bounding volumes overlap cannot both be right: of one label they are one
/// instance seen twice (merged, and the pose re-estimated by a caller-given function); of two labels the
/// weaker is dropped. Hypotheses that do not overlap are kept, so two instances of one object survive.
/// Works on any hypothesis type H with members `object`, `T_scene_model` (Eigen::Matrix4f) and `score`.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cstddef>
#include <numeric>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/pose.hpp"

namespace c2f {

namespace detail {
/// Sorts hypotheses by descending score, ties in input order. Sorts indices: std::stable_sort's temporary
/// buffer ignores over-alignment (GCC 12), which breaks types holding an Eigen::Matrix4f under AVX-512.
template <class H>
void sort_by_score(std::vector<H>& hyps) {
  std::vector<std::size_t> order(hyps.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return hyps[a].score > hyps[b].score; });
  std::vector<H> sorted;
  sorted.reserve(hyps.size());
  for (std::size_t i : order) sorted.push_back(std::move(hyps[i]));
  hyps.swap(sorted);
}
}  // namespace detail

/// Share of the posed box a (model-frame box, pose T_a) that lies inside the posed box b, in [0, 1],
/// estimated on a samples^3 grid of a's volume.
inline double box_overlap(const Eigen::AlignedBox3f& a, const Eigen::Matrix4f& T_scene_a, const Eigen::AlignedBox3f& b,
                          const Eigen::Matrix4f& T_scene_b, std::size_t samples = 6) {
  if (a.isEmpty() || b.isEmpty() || samples == 0) return 0.0;
  const Eigen::Matrix4f T_b_a = inverse_pose(T_scene_b) * T_scene_a;
  const Eigen::Vector3f lo = a.min(), ext = a.sizes();
  std::size_t inside = 0;
  for (std::size_t i = 0; i < samples; ++i)
    for (std::size_t j = 0; j < samples; ++j)
      for (std::size_t k = 0; k < samples; ++k) {
        const Eigen::Vector3f f((float(i) + 0.5f) / float(samples), (float(j) + 0.5f) / float(samples),
                                (float(k) + 0.5f) / float(samples));
        const Eigen::Vector3f p = lo + ext.cwiseProduct(f);
        const Eigen::Vector3f q = T_b_a.topLeftCorner<3, 3>() * p + T_b_a.topRightCorner<3, 1>();
        // a thin box (a planar model) still contains what lies within it up to a tolerance
        if ((q.array() >= b.min().array() - 1e-4f).all() && (q.array() <= b.max().array() + 1e-4f).all()) ++inside;
      }
  return double(inside) / double(samples * samples * samples);
}

/// Parameters of non_maximum_suppression().
struct NmsParams {
  double max_translation = 0.01;  ///< hypotheses of one object closer than this [m] ...
  double max_rotation = 0.26;     ///< ... and rotated less than this [rad] (15 degrees) are duplicates
};

/// True when two hypotheses are duplicates: the same object in nearly the same pose.
template <class H>
bool is_duplicate(const H& a, const H& b, const NmsParams& params = {}) {
  if (a.object != b.object) return false;
  const PoseError e = pose_error(a.T_scene_model, b.T_scene_model);
  return e.translation < params.max_translation && e.rotation < params.max_rotation;
}

/// Keeps the best-scoring hypothesis of every group of duplicates (same object, nearly the same pose).
/// Output is sorted by descending score (ties keep input order).
template <class H>
[[nodiscard]] std::vector<H> non_maximum_suppression(std::vector<H> hyps, const NmsParams& params = {}) {
  detail::sort_by_score(hyps);
  std::vector<H> kept;
  for (H& h : hyps) {
    const bool duplicate =
        std::any_of(kept.begin(), kept.end(), [&](const H& k) { return is_duplicate(h, k, params); });
    if (!duplicate) kept.push_back(std::move(h));
  }
  return kept;
}

/// Parameters of drop_outsupported().
struct SupportParams {
  double margin = 0.0;  ///< a rival may score at most this much lower, >= 0 (0: off)
  double ratio = 1.5;   ///< ... and needs at least this many times the support, >= 1
};

/// Competing poses of one instance, decided by keypoint support: a hypothesis is dropped when a kept one
/// of the same object overlaps it (posed boxes, min_overlap) in a pose that is not a duplicate (nms),
/// scores at most `margin` below it and has at least `ratio` times its support. Hypotheses are taken by
/// descending support (ties: score, then input order), so the result does not depend on the input order
/// otherwise. `support_of(h)` gives a hypothesis' support (e.g. its RANSAC inliers).
template <class H, class BoxOf, class SupportOf>
[[nodiscard]] std::vector<H> drop_outsupported(std::vector<H> hyps, BoxOf&& box_of, SupportOf&& support_of,
                                               const SupportParams& params, const NmsParams& nms, double min_overlap) {
  detail::require(params.margin >= 0.0 && params.ratio >= 1.0, "drop_outsupported: margin must be >= 0 and ratio >= 1");
  if (params.margin <= 0.0 || hyps.size() < 2) return hyps;
  std::vector<std::size_t> order(hyps.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    const double sa = double(support_of(hyps[a])), sb = double(support_of(hyps[b]));
    if (sa != sb) return sa > sb;
    return hyps[a].score > hyps[b].score;
  });
  std::vector<char> keep(hyps.size(), 0);
  std::vector<std::size_t> kept;
  for (std::size_t h : order) {
    const H& x = hyps[h];
    bool dominated = false;
    for (std::size_t g : kept) {
      const H& y = hyps[g];
      if (y.object != x.object || y.score < x.score - params.margin) continue;
      if (double(support_of(y)) < params.ratio * double(support_of(x))) continue;
      if (is_duplicate(y, x, nms)) continue;  // the same pose: NMS keeps one
      const Eigen::AlignedBox3f box = box_of(x.object);
      const double o = std::max(box_overlap(box, x.T_scene_model, box, y.T_scene_model),
                                box_overlap(box, y.T_scene_model, box, x.T_scene_model));
      if (o >= min_overlap) {
        dominated = true;
        break;
      }
    }
    if (!dominated) keep[h] = 1, kept.push_back(h);
  }
  std::vector<H> out;
  for (std::size_t h = 0; h < hyps.size(); ++h)
    if (keep[h]) out.push_back(std::move(hyps[h]));
  return out;
}

/// Parameters of enforce_scene_consistency().
struct SceneConsistencyParams {
  double min_overlap = 0.3;  ///< boxes overlap when this share of either one lies in the other, in (0, 1]
};

/// Resolves overlapping hypotheses, strongest first.
/// @param box_of  `box_of(object)` gives the object's model-frame bounding box
/// @param merge   `merge(const H& kept, const H& weaker) -> H` re-estimates one hypothesis from both
/// @return the consistent hypotheses, by descending score
template <class H, class BoxOf, class Merge>
[[nodiscard]] std::vector<H> enforce_scene_consistency(std::vector<H> hyps, BoxOf&& box_of, Merge&& merge,
                                                       const SceneConsistencyParams& params = {}) {
  detail::require(params.min_overlap > 0.0 && params.min_overlap <= 1.0,
                  "enforce_scene_consistency: min_overlap must be in (0, 1], got ", params.min_overlap);
  detail::sort_by_score(hyps);
  std::vector<H> kept;
  for (H& h : hyps) {
    const Eigen::AlignedBox3f bh = box_of(h.object);
    std::size_t hit = kept.size();
    for (std::size_t k = 0; k < kept.size() && hit == kept.size(); ++k) {
      const Eigen::AlignedBox3f bk = box_of(kept[k].object);
      const double o = std::max(box_overlap(bh, h.T_scene_model, bk, kept[k].T_scene_model),
                                box_overlap(bk, kept[k].T_scene_model, bh, h.T_scene_model));
      if (o >= params.min_overlap) hit = k;
    }
    if (hit == kept.size()) {
      kept.push_back(std::move(h));
    } else if (kept[hit].object == h.object) {
      kept[hit] = merge(kept[hit], h);  // one instance seen twice
    }                                   // else: a weaker hypothesis of another object in the same space is dropped
  }
  detail::sort_by_score(kept);
  return kept;
}

}  // namespace c2f
