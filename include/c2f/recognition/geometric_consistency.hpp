#pragma once
/// @file
/// Geometric consistency grouping (Chen & Bhanu 2007; PCL's GeometricConsistencyGrouping without
/// its hidden constants): a rigid motion keeps distances, so two correspondences (s_i, m_i), (s_j, m_j)
/// of one instance satisfy | |s_i - s_j| - |m_i - m_j| | < consensus_distance. Seeds are taken in
/// ascending descriptor distance; each grows a group of correspondences consistent with every
/// member, and every correspondence joins one group at most. Two instances of one object fall into
/// different groups because distances across instances do not match model distances.
/// Complexity: O(C^2 g) distance checks for C correspondences and groups of size g (each candidate is
/// checked against the members of the growing group), O(C) memory.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/recognition/matching.hpp"

namespace c2f {

/// Parameters of group_correspondences().
struct GroupingParams {
  float consensus_distance = 0.01f;  ///< largest disagreement of pairwise distances [m] (PCL: gc_size)
  std::size_t min_group_size = 5;    ///< smaller groups are dropped (PCL: gc_threshold), >= 3
  std::size_t max_groups = 5;        ///< groups returned at most, largest first
  std::size_t max_seeds = 100;       ///< seeds tried at most (the best-matching unassigned ones)
};

/// A group of mutually consistent correspondences: one instance hypothesis.
struct CorrespondenceGroup {
  std::vector<std::size_t> members;  ///< indices into the correspondence vector, in the order they joined
};

/// Groups correspondences whose scene and model points keep their pairwise distances.
/// @param scene_points 3 x Ns scene keypoints [m], indexed by Correspondence::query
/// @param model_points 3 x Nm model keypoints [m], indexed by Correspondence::model
/// @return groups of at least min_group_size, largest first (ties by seed order)
/// @throws c2f::invalid_argument on an out-of-range correspondence or parameters out of range
[[nodiscard]] inline std::vector<CorrespondenceGroup> group_correspondences(const std::vector<Correspondence>& matches,
                                                                            const Eigen::Matrix3Xf& scene_points,
                                                                            const Eigen::Matrix3Xf& model_points,
                                                                            const GroupingParams& params = {}) {
  const char* fn = "group_correspondences: ";
  detail::require(params.consensus_distance > 0.0f, fn, "consensus_distance must be > 0 [m]");
  detail::require(params.min_group_size >= 3, fn, "min_group_size must be >= 3, got ", params.min_group_size);
  for (std::size_t i = 0; i < matches.size(); ++i)
    detail::require(
        matches[i].query < std::size_t(scene_points.cols()) && matches[i].model < std::size_t(model_points.cols()), fn,
        "correspondence ", i, " refers to a point out of range");
  std::vector<std::size_t> order(matches.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return matches[a].sq_dist < matches[b].sq_dist; });
  std::vector<char> taken(matches.size(), 0);
  std::vector<CorrespondenceGroup> groups;
  std::size_t seeds = 0;
  for (std::size_t oi = 0; oi < order.size() && seeds < params.max_seeds; ++oi) {
    const std::size_t seed = order[oi];
    if (taken[seed]) continue;
    ++seeds;
    CorrespondenceGroup g;
    g.members.push_back(seed);
    for (std::size_t oj = 0; oj < order.size(); ++oj) {
      const std::size_t c = order[oj];
      if (c == seed || taken[c]) continue;
      const auto sc = scene_points.col(Eigen::Index(matches[c].query));
      const auto mc = model_points.col(Eigen::Index(matches[c].model));
      bool ok = true;
      for (std::size_t m : g.members) {
        const float ds = (sc - scene_points.col(Eigen::Index(matches[m].query))).norm();
        const float dm = (mc - model_points.col(Eigen::Index(matches[m].model))).norm();
        if (std::abs(ds - dm) >= params.consensus_distance) {
          ok = false;
          break;
        }
      }
      if (ok) g.members.push_back(c);
    }
    if (g.members.size() >= params.min_group_size) {
      for (std::size_t m : g.members) taken[m] = 1;
      groups.push_back(std::move(g));
    }
  }
  std::stable_sort(groups.begin(), groups.end(), [](const CorrespondenceGroup& a, const CorrespondenceGroup& b) {
    return a.members.size() > b.members.size();
  });
  if (groups.size() > params.max_groups) groups.resize(params.max_groups);
  return groups;
}

}  // namespace c2f
