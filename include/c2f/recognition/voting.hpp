#pragma once
/// @file
/// Voting ("scene synthesis", Section 3.1): the top-t candidate surfaces of a segment vote for their
/// objects; the segment takes the winning object as its one uniform label, and the ranked objects
/// are the candidates handed to the fine stage.

#include <algorithm>
#include <cstddef>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/lnbnn.hpp"

namespace c2f {

/// How candidate surfaces turn into object votes.
enum class VotingRule {
  surface_count,  ///< one vote per candidate surface; ties broken by the summed LNBNN score
  score_sum,      ///< objects ranked by the sum of their surfaces' LNBNN scores (lower is better)
};

/// Parameters of vote().
struct VotingParams {
  VotingRule rule = VotingRule::surface_count;  ///< the voting rule
  std::size_t max_objects = 3;                  ///< candidate objects kept per segment
  double min_vote_share = 0.0;                  ///< drop objects with a smaller share of the votes, in [0, 1]
};

/// A candidate object of one segment.
struct ObjectCandidate {
  std::size_t object = 0;             ///< object id
  std::size_t votes = 0;              ///< candidate surfaces of this object among the top t
  double score = 0.0;                 ///< summed LNBNN score of those surfaces (<= 0, lower is better)
  double vote_share = 0.0;            ///< votes / all votes of the segment, in [0, 1]
  std::vector<std::size_t> surfaces;  ///< its candidate surfaces, best first
};

/// Ranks the objects of a segment's LNBNN candidates, best first (ties by object id).
/// @throws c2f::invalid_argument when min_vote_share is outside [0, 1] or max_objects == 0
[[nodiscard]] inline std::vector<ObjectCandidate> vote(const LnbnnResult& lnbnn, const VotingParams& params = {}) {
  detail::require(params.max_objects > 0, "vote: max_objects must be > 0");
  detail::require(params.min_vote_share >= 0.0 && params.min_vote_share <= 1.0,
                  "vote: min_vote_share must be in [0, 1], got ", params.min_vote_share);
  std::vector<ObjectCandidate> objects;
  for (const SurfaceCandidate& c : lnbnn.candidates) {  // candidates are best first
    auto it =
        std::find_if(objects.begin(), objects.end(), [&](const ObjectCandidate& o) { return o.object == c.object; });
    if (it == objects.end()) it = objects.insert(objects.end(), ObjectCandidate{c.object, 0, 0.0, 0.0, {}});
    ++it->votes;
    it->score += c.score;
    it->surfaces.push_back(c.surface);
  }
  const double total = double(lnbnn.candidates.size());
  for (auto& o : objects) o.vote_share = total > 0 ? double(o.votes) / total : 0.0;
  auto better = [&](const ObjectCandidate& a, const ObjectCandidate& b) {
    if (params.rule == VotingRule::surface_count && a.votes != b.votes) return a.votes > b.votes;
    if (a.score != b.score) return a.score < b.score;
    return a.object < b.object;
  };
  std::sort(objects.begin(), objects.end(), better);
  objects.erase(std::remove_if(objects.begin(), objects.end(),
                               [&](const ObjectCandidate& o) { return o.vote_share < params.min_vote_share; }),
                objects.end());
  if (objects.size() > params.max_objects) objects.resize(params.max_objects);
  return objects;
}

/// One segment of a synthesised scene: its uniform label and its candidate objects.
struct SegmentHypotheses {
  std::size_t label = invalid_index;        ///< winning object id, or invalid_index when nothing voted
  std::vector<ObjectCandidate> candidates;  ///< ranked candidate objects, best first
};

/// Scene synthesis: votes in every segment; segment i takes the label of its winning object.
[[nodiscard]] inline std::vector<SegmentHypotheses> synthesize_scene(const std::vector<LnbnnResult>& segments,
                                                                     const VotingParams& params = {}) {
  std::vector<SegmentHypotheses> scene(segments.size());
  for (std::size_t i = 0; i < segments.size(); ++i) {
    scene[i].candidates = vote(segments[i], params);
    if (!scene[i].candidates.empty()) scene[i].label = scene[i].candidates.front().object;
  }
  return scene;
}

}  // namespace c2f
