#pragma once
/// @file
/// Why a scene gave the detections it gave: per segment the coarse stage's candidate objects with their
/// votes and matches, and per pose hypothesis the stage that ended it with the number that did. Filled by
/// Recognizer::recognize when given a RecognitionExplanation; `explanation_text` prints it.

#include <Eigen/Core>
#include <cstddef>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace c2f {

/// The stage at which a hypothesis (or a candidate) ended.
enum class Stage {
  matches,           ///< too few descriptor correspondences (the match-number check)
  grouping,          ///< no geometric-consistency group
  ransac,            ///< RANSAC found no consensus in the group
  keypoint_support,  ///< too few RANSAC inliers for the segment's keypoints (min_keypoint_support)
  duplicate,         ///< the same pose as a larger group's hypothesis of the segment
  score,             ///< verifier score below min_score
  model_inliers,     ///< the segment explains too little of the posed model (min_model_inlier_ratio)
  free_space,        ///< the depth image sees through the posed model (max_free_space_violation)
  support_plane,     ///< the posed model sinks into the support plane (max_below_plane)
  colour,            ///< the print disagrees with the segment's colours (colour_veto)
  validator,         ///< a validator of the program's own (RecognizerStages::validators) dropped it
  outsupported,      ///< a competing pose of the instance has far more support (support_margin)
  nms,               ///< a better-scoring duplicate (non-maximum suppression)
  consistency,       ///< overlaps a better hypothesis of the scene (scene consistency), or merged into it
  detected           ///< a detection
};

inline const char* stage_name(Stage s) {
  switch (s) {
    case Stage::matches:
      return "matches";
    case Stage::grouping:
      return "grouping";
    case Stage::ransac:
      return "ransac";
    case Stage::keypoint_support:
      return "keypoint_support";
    case Stage::duplicate:
      return "duplicate";
    case Stage::score:
      return "score";
    case Stage::model_inliers:
      return "model_inliers";
    case Stage::free_space:
      return "free_space";
    case Stage::support_plane:
      return "support_plane";
    case Stage::colour:
      return "colour";
    case Stage::validator:
      return "validator";
    case Stage::outsupported:
      return "outsupported";
    case Stage::nms:
      return "nms";
    case Stage::consistency:
      return "consistency";
    case Stage::detected:
      return "detected";
  }
  return "?";
}

namespace detail {
/// The parts of a record's reason as one text, numbers to 3 significant digits.
template <class... Parts>
std::string reason_text(const Parts&... parts) {
  std::ostringstream os;
  os.precision(3);
  (os << ... << parts);
  return os.str();
}
}  // namespace detail

/// A candidate object of one segment, after the coarse stage and the matching.
struct CandidateRecord {
  std::size_t object = 0;
  std::string name;
  double vote_share = 0.0;      ///< its share of the segment's votes (summed over descriptor types)
  std::size_t surfaces = 0;     ///< its candidate surfaces
  std::size_t matches = 0;      ///< descriptor correspondences (all types)
  std::size_t min_matches = 0;  ///< what the match-number check needs
  std::size_t groups = 0;       ///< geometric-consistency groups of those correspondences
  std::size_t hypotheses = 0;   ///< RANSAC hypotheses of its groups
};

/// One segment: its size and its candidates, best first.
struct SegmentRecord {
  std::size_t segment = 0;
  std::size_t points = 0, keypoints = 0;
  std::vector<CandidateRecord> candidates;
};

/// One pose hypothesis: where it came from, what it scored, and where it ended.
struct HypothesisRecord {
  std::size_t segment = 0, object = 0, group = 0;
  std::string name;
  std::size_t group_size = 0, ransac_inliers = 0, required_inliers = 0;
  double score = 0.0, model_inlier_ratio = 0.0, scene_inlier_ratio = 0.0, free_space_violation = 0.0;
  double colour_correlation = std::numeric_limits<double>::quiet_NaN();
  Eigen::Matrix4f T_scene_model = Eigen::Matrix4f::Identity();
  Stage stage = Stage::detected;
  std::string reason;  ///< the number that ended it against its threshold, e.g. "score 0.21 < min_score 0.30"
};

/// What recognize() saw, per segment and per hypothesis.
struct RecognitionExplanation {
  std::vector<SegmentRecord> segments;
  std::vector<HypothesisRecord> hypotheses;
};

/// The explanation as text: a block per segment, its candidates, and its hypotheses with their ends.
inline std::string explanation_text(const RecognitionExplanation& e) {
  std::string out;
  char line[512];
  for (const SegmentRecord& s : e.segments) {
    std::snprintf(line, sizeof line, "segment %zu: %zu points, %zu keypoints, %zu candidates\n", s.segment, s.points,
                  s.keypoints, s.candidates.size());
    out += line;
    for (const CandidateRecord& c : s.candidates) {
      std::snprintf(
          line, sizeof line,
          "  candidate %-20s votes %.2f (%zu surfaces), %zu matches (needs %zu), %zu groups, %zu hypotheses\n",
          c.name.c_str(), c.vote_share, c.surfaces, c.matches, c.min_matches, c.groups, c.hypotheses);
      out += line;
    }
    for (const HypothesisRecord& h : e.hypotheses) {
      if (h.segment != s.segment) continue;
      const Eigen::Vector3f t = h.T_scene_model.topRightCorner<3, 1>();
      std::snprintf(line, sizeof line,
                    "    %-20s group %zu (%zu pairs), RANSAC %zu inliers, score %.3f, model inliers %.2f, free space "
                    "%.2f, t (%.0f, %.0f, %.0f) mm: %s%s%s\n",
                    h.name.c_str(), h.group, h.group_size, h.ransac_inliers, h.score, h.model_inlier_ratio,
                    h.free_space_violation, 1000 * t.x(), 1000 * t.y(), 1000 * t.z(), stage_name(h.stage),
                    h.reason.empty() ? "" : ": ", h.reason.c_str());
      out += line;
    }
  }
  return out;
}

}  // namespace c2f
