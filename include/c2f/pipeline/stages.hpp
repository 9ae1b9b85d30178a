#pragma once
/// @file
/// The replaceable stages of c2f::Recognizer. Each stage is a function object with its own parameters; the
/// Recognizer calls them through RecognizerStages, whose defaults are the built-in stages below (made from
/// RecognizerParams by Recognizer::default_stages). A program replaces one stage, or wraps the built-in one, and
/// keeps the others:
///
/// @code
/// auto stages = recognizer.stages();
/// stages.validators.push_back({"within reach", c2f::Stage::validator,
///     [](c2f::Detection& d, const auto&, std::string& why) {
///       if (d.T_scene_model(2, 3) < 1.2f) return true;
///       why = "farther than 1.2 m";
///       return false;
///     }});
/// recognizer.set_stages(std::move(stages));
/// @endcode
///
/// The threads and the seed of every call come from the Recognizer (RecognizerParams::num_threads, ransac.seed)
/// in StageContext; the built-in stages use those and not the num_threads or seed fields of their own
/// parameters, so that a result never depends on the thread count.
///
/// The Recognizer calls the stages of different segments at once from its worker threads (and from recognize()
/// calls made at once): a stage must be safe to call concurrently, as the built-in ones are (they keep no state).
/// The validators and the scene-level steps run on the thread that called recognize(), so they too run at once
/// where recognize() is called from several threads at once. What a stage gives back is
/// checked: a pair, an inlier, an object or a segment the scene does not have, or a NaN pose or score, is a
/// c2f::invalid_argument.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "c2f/core/types.hpp"
#include "c2f/pipeline/detection.hpp"
#include "c2f/pipeline/explanation.hpp"
#include "c2f/recognition/geometric_consistency.hpp"
#include "c2f/recognition/matching.hpp"
#include "c2f/recognition/voting.hpp"
#include "c2f/registration/icp.hpp"
#include "c2f/registration/ransac.hpp"
#include "c2f/registration/revolution.hpp"
#include "c2f/search/feature_database.hpp"
#include "c2f/search/indexed_cloud.hpp"
#include "c2f/search/lnbnn.hpp"
#include "c2f/verification/free_space.hpp"
#include "c2f/verification/normal_histogram.hpp"
#include "c2f/verification/scene_consistency.hpp"

namespace c2f {

/// A segment's descriptors of type t (0 = primary, t = 1 + position in SceneSegment::extra), or nullptr when it
/// has none of that type.
inline const DescriptorMatrix* segment_descriptors(const SceneSegment& seg, std::size_t t) {
  if (t == 0) return &seg.descriptors;
  return t - 1 < seg.extra.size() ? &seg.extra[t - 1].descriptors : nullptr;
}

/// Where a stage is called from. The Recognizer fills it; a stage reads what it needs.
struct StageContext {
  std::size_t segment = 0;               ///< the segment's position in the scene
  std::size_t object = invalid_index;    ///< the candidate object (invalid_index in the coarse stage)
  std::size_t candidate = 0;             ///< the candidate's rank in the segment (matching, grouping, pose)
  std::size_t group = 0;                 ///< the correspondence group (pose)
  std::size_t type = 0;                  ///< the descriptor type (matching stage; 0 = primary)
  std::size_t threads = 1;               ///< threads the call may use, >= 1
  std::uint64_t seed = 0;                ///< this call's seed (pose stage): the same on any thread count
  const RevolutionAxis* axis = nullptr;  ///< the object's axis of near symmetry (fine stages; may be unfound)
};

/// One candidate object of a segment, as the coarse stage gives it.
struct CoarseCandidate {
  std::size_t object = 0;
  double vote_share = 0.0;           ///< its share of the segment's votes, summed over the descriptor types
  std::size_t rank = invalid_index;  ///< position among the primary type's candidates (invalid_index: not among them)
  /// candidate surfaces per descriptor type (0 = primary): indices into that type's database; the matching stage
  /// matches the segment against these
  std::vector<std::vector<std::size_t>> surfaces;
};

/// What a validator sees besides the hypothesis: references to recognize()'s data, valid during the call only.
template <class PointIndex>
struct ValidationInput {
  const std::vector<SceneSegment>& segments;  ///< the scene's segments (Detection::segments indexes them)
  const IndexedCloud<PointIndex>& model;      ///< the object's dense model, model frame
  const Eigen::Matrix3Xf& model_colours;      ///< its colours (Recognizer::set_model_colours; empty: none)
  const DepthImage* depth;                    ///< the scene's depth image (nearest depths over the window), or nullptr
  const Eigen::Vector4f* support_plane;       ///< the support plane (n, d), or nullptr
};

/// One check of the validation chain (RecognizerStages::validators).
template <class PointIndex>
struct Validator {
  std::string name;                ///< what it checks (for the reader of the explanation)
  Stage stage = Stage::validator;  ///< where the explanation records a hypothesis it drops
  /// true: the hypothesis passes. It may fill the hypothesis' statistics; where it fails it says why in `reason`.
  std::function<bool(Detection&, const ValidationInput<PointIndex>&, std::string& reason)> check;
};

/// The built-in coarse stage: LNBNN over each descriptor type's merged index and voting, combined over the types
/// as Recognizer::add_descriptor_type describes.
template <class DbIndex>
struct CoarseStage {
  LnbnnParams lnbnn;
  VotingParams voting;

  /// @param databases the database of each descriptor type (0 = primary)
  std::vector<CoarseCandidate> operator()(const SceneSegment& seg,
                                          const std::vector<const FeatureDatabase<DbIndex>*>& databases,
                                          const StageContext& ctx) const {
    const std::size_t types = databases.size();
    LnbnnParams lp = lnbnn;
    lp.num_threads = ctx.threads;
    std::vector<CoarseCandidate> out;
    auto entry = [&](std::size_t object) -> CoarseCandidate& {
      for (auto& c : out)
        if (c.object == object) return c;
      out.push_back({object, 0.0, invalid_index, std::vector<std::vector<std::size_t>>(types)});
      return out.back();
    };
    for (std::size_t t = 0; t < types; ++t) {
      const DescriptorMatrix* d = segment_descriptors(seg, t);
      if (!d || d->rows() == 0) continue;
      const std::vector<ObjectCandidate> votes = vote(c2f::lnbnn(*databases[t], *d, lp), voting);
      for (std::size_t r = 0; r < votes.size(); ++r) {
        CoarseCandidate& c = entry(votes[r].object);
        c.vote_share += votes[r].vote_share;
        c.surfaces[t] = votes[r].surfaces;
        if (t == 0) c.rank = r;
      }
    }
    for (auto& c : out) same_views(c, databases);
    if (types > 1)  // one type: the vote's own order (its rule), exactly as without extra types
      std::stable_sort(out.begin(), out.end(), [](const CoarseCandidate& a, const CoarseCandidate& b) {
        if (a.vote_share != b.vote_share) return a.vote_share > b.vote_share;
        return a.rank < b.rank;
      });
    return out;
  }

  /// A type that did not vote for a candidate gets its surfaces of the views the other types chose.
  static void same_views(CoarseCandidate& c, const std::vector<const FeatureDatabase<DbIndex>*>& databases) {
    const std::size_t types = databases.size();
    for (std::size_t t = 0; t < types; ++t) {
      if (!c.surfaces[t].empty()) continue;
      const auto [first, count] = databases[t]->object_surfaces(c.object);
      for (std::size_t u = 0; u < types; ++u)
        for (std::size_t s : c.surfaces[u]) {
          const std::size_t view = databases[u]->surface(s).view;
          for (std::size_t k = first; k < first + count; ++k)
            if (databases[t]->surface(k).view == view &&
                std::find(c.surfaces[t].begin(), c.surfaces[t].end(), k) == c.surfaces[t].end())
              c.surfaces[t].push_back(k);
        }
    }
  }
};

/// The built-in matching stage: match_surfaces through an index of type MatchIndex over the candidate's rows.
/// The parameters are the descriptor type's (RecognizerParams::matching, or add_descriptor_type's).
template <class MatchIndex, class DbIndex>
struct MatchingStage {
  std::vector<Correspondence> operator()(const FeatureDatabase<DbIndex>& db, DescriptorView scene,
                                         const std::vector<std::size_t>& surfaces, const MatchParams& params,
                                         const StageContext& ctx) const {
    MatchParams mp = params;
    mp.num_threads = ctx.threads;
    return match_surfaces<MatchIndex>(db, scene, surfaces, mp);
  }
};

/// The built-in grouping stage: geometric consistency (group_correspondences).
struct GroupingStage {
  GroupingParams params;
  std::vector<CorrespondenceGroup> operator()(const std::vector<Correspondence>& matches, const Eigen::Matrix3Xf& scene,
                                              const Eigen::Matrix3Xf& model, const StageContext&) const {
    return group_correspondences(matches, scene, model, params);
  }
};

/// The built-in pose stage: Umeyama inside RANSAC, seeded by the context.
struct RansacStage {
  RansacParams params;
  /// @param model the group's model keypoints (source), @param scene its scene keypoints (target), pair k is
  ///        column k of both; RansacResult::T_target_source is the pose model -> scene
  RansacResult operator()(const Eigen::Matrix3Xf& model, const Eigen::Matrix3Xf& scene, const StageContext& ctx) const {
    RansacParams rp = params;
    rp.num_threads = ctx.threads;
    rp.seed = ctx.seed;
    return ransac(model, scene, rp);
  }
};

/// The built-in refinement: ICP of the segment's points onto the model. With anchors (RANSAC's inlier keypoint
/// pairs) point-to-plane ICP runs twice where the model has no axis of near symmetry: anchored, then on the surface
/// alone from there (the anchors are true only to the keypoint spacing; a mug or a can keeps them, which pin its
/// turn about the axis).
template <class PointIndex>
struct IcpStage {
  IcpParams params;
  /// @param T_model_segment the starting pose segment -> model; IcpResult::T_target_source is the refined one
  IcpResult operator()(const Eigen::Matrix3Xf& segment, const IndexedCloud<PointIndex>& model,
                       const Eigen::Matrix4f& T_model_segment, const IcpAnchors* anchors,
                       const StageContext& ctx) const {
    IcpParams ip = params;
    ip.num_threads = ctx.threads;
    if (!model.has_normals()) ip.method = IcpMethod::point_to_point;
    const bool anchored = anchors && anchors->weight > 0.0 && anchors->source.cols() > 0;
    IcpResult ir = icp(segment, model, T_model_segment, ip, anchored ? anchors : nullptr);
    if (anchored && ir.converged && ip.method == IcpMethod::point_to_plane && !(ctx.axis && ctx.axis->found)) {
      const IcpResult fine = icp(segment, model, ir.T_target_source, ip);
      if (fine.converged) ir = fine;
    }
    return ir;
  }
};

/// The built-in verifier: the 20 x 20 normal-histogram intersection and the inlier ratios (verify_pose).
template <class PointIndex>
struct VerifierStage {
  VerificationParams params;
  VerificationResult operator()(const IndexedCloud<PointIndex>& model, const IndexedCloud<PointIndex>& segment,
                                const Eigen::Matrix4f& T_scene_model, const StageContext&) const {
    return verify_pose(model, segment, T_scene_model, params);
  }
};

/// The built-in free-space validator: the share of the posed model's tested points that the depth image sees
/// through (Detection::stats.free_space_violation); passes without a depth image.
template <class PointIndex>
struct FreeSpaceValidator {
  FreeSpaceParams params;
  double max_violation = 0.1;  ///< RecognizerParams::max_free_space_violation
  static double violation(const Detection& d, const IndexedCloud<PointIndex>& model, const DepthImage* depth,
                          const FreeSpaceParams& params) {
    if (!depth || depth->empty() || !model.has_normals()) return 0.0;
    return free_space_check(model.points(), model.normals(), d.T_scene_model, *depth, params).violation_ratio();
  }
  bool operator()(Detection& d, const ValidationInput<PointIndex>& in, std::string& reason) const {
    d.stats.free_space_violation = violation(d, in.model, in.depth, params);
    if (d.stats.free_space_violation <= max_violation) return true;
    reason = detail::reason_text("free-space violations ", d.stats.free_space_violation, " > max_free_space_violation ",
                                 max_violation);
    return false;
  }
};

/// The built-in support-plane validator: the share of the posed model's points below the plane by more than the
/// tolerance (Detection::stats.below_plane); passes without a plane.
template <class PointIndex>
struct SupportPlaneValidator {
  double max_below = 0.1;   ///< RecognizerParams::max_below_plane
  float tolerance = 0.01f;  ///< RecognizerParams::plane_tolerance [m]
  /// Fills d.stats.below_plane; false (and nothing filled) without a usable plane.
  static bool measure(Detection& d, const Eigen::Matrix3Xf& model_points, const Eigen::Vector4f* plane,
                      float tolerance) {
    if (!plane || !plane->allFinite() || plane->head<3>().norm() < 1e-6f) return false;
    const Eigen::Vector3f n = plane->head<3>().normalized();
    const float off = (*plane)(3) / plane->head<3>().norm();
    const Eigen::Index step = std::max<Eigen::Index>(1, model_points.cols() / 2000);
    const Eigen::Matrix3f R = d.T_scene_model.topLeftCorner<3, 3>();
    const Eigen::Vector3f t = d.T_scene_model.topRightCorner<3, 1>();
    std::size_t below = 0, total = 0;
    for (Eigen::Index i = 0; i < model_points.cols(); i += step, ++total)
      if (n.dot(R * model_points.col(i) + t) + off < -tolerance) ++below;
    d.stats.below_plane = total ? double(below) / double(total) : 0.0;
    return true;
  }
  bool operator()(Detection& d, const ValidationInput<PointIndex>& in, std::string& reason) const {
    if (!measure(d, in.model.points(), in.support_plane, tolerance) || d.stats.below_plane <= max_below) return true;
    reason = detail::reason_text("model points below the support plane ", d.stats.below_plane, " > max_below_plane ",
                                 max_below);
    return false;
  }
};

/// The built-in colour validator: the chromaticity correlation of the segments' colours with the posed model's
/// (Detection::stats.colour_correlation); passes without colours on both sides and where the print says nothing.
template <class PointIndex>
struct ColourValidator {
  double veto = 0.0;               ///< RecognizerParams::colour_veto, in [-1, 1]
  float inlier_distance = 0.005f;  ///< VerificationParams::inlier_distance [m]
  std::size_t max_points = 2000;   ///< RevolutionParams::max_points
  /// Fills d.stats.colour_correlation from the colours of d's segments; false (nothing filled) where a side has none.
  static bool measure(Detection& d, const IndexedCloud<PointIndex>& model, const Eigen::Matrix3Xf& model_colours,
                      const std::vector<SceneSegment>& segments, float inlier_distance, std::size_t max_points) {
    if (model_colours.cols() == 0) return false;
    Eigen::Index n = 0;
    for (std::size_t s : d.segments) {
      if (segments[s].colours.cols() == 0) return false;
      n += segments[s].points.cols();
    }
    Eigen::Matrix3Xf P(3, n), C(3, n);
    n = 0;
    for (std::size_t s : d.segments) {
      P.middleCols(n, segments[s].points.cols()) = segments[s].points;
      C.middleCols(n, segments[s].points.cols()) = segments[s].colours;
      n += segments[s].points.cols();
    }
    d.stats.colour_correlation =
        detail::colour_correlation(model, model_colours, P, C, d.T_scene_model, inlier_distance, max_points);
    return true;
  }
  bool operator()(Detection& d, const ValidationInput<PointIndex>& in, std::string& reason) const {
    if (!measure(d, in.model, in.model_colours, in.segments, inlier_distance, max_points)) return true;
    if (!(d.stats.colour_correlation < veto)) return true;  // NaN passes
    reason = detail::reason_text("colour correlation ", d.stats.colour_correlation, " < colour_veto ", veto);
    return false;
  }
};

/// What the scene-level stages (support, nms, consistency) get besides the hypotheses: functions over recognize()'s
/// data, valid during the call only.
struct SceneInput {
  std::function<Eigen::AlignedBox3f(std::size_t object)> box_of;  ///< an object's model bounding box, model frame
  /// One instance seen in two segments: `kept`'s pose re-estimated on both segments' points (ICP, verifier), or
  /// `kept` where that scores lower.
  std::function<Detection(const Detection& kept, const Detection& weaker)> merge;
};

/// The built-in support comparison: of competing poses of one instance, one with far more RANSAC inliers stands
/// (drop_outsupported; RecognizerParams::support_margin, support_ratio).
struct SupportStage {
  SupportParams params;      ///< margin 0: off
  NmsParams nms;             ///< what a duplicate (not a competing pose) is
  double min_overlap = 0.3;  ///< SceneConsistencyParams::min_overlap
  std::vector<Detection> operator()(std::vector<Detection> hyps, const SceneInput& in) const {
    return drop_outsupported(
        std::move(hyps), in.box_of, [](const Detection& d) { return d.stats.ransac_inliers; }, params, nms,
        min_overlap);
  }
};

/// The built-in non-maximum suppression: of duplicates (one object, nearly one pose) the best-scoring stands.
struct NmsStage {
  NmsParams params;
  std::vector<Detection> operator()(std::vector<Detection> hyps, const SceneInput&) const {
    return non_maximum_suppression(std::move(hyps), params);
  }
};

/// The built-in scene consistency: overlapping hypotheses resolved strongest first; one instance in two segments
/// merged (enforce_scene_consistency).
struct ConsistencyStage {
  SceneConsistencyParams params;
  std::vector<Detection> operator()(std::vector<Detection> hyps, const SceneInput& in) const {
    return enforce_scene_consistency(std::move(hyps), in.box_of, in.merge, params);
  }
};

/// The stages a Recognizer runs, in order: coarse, then per candidate the matching (once per descriptor type),
/// the match-number check, the grouping and per group the pose, the refinement and the verifier; then the
/// validators on every hypothesis that passes min_score and min_model_inlier_ratio, then on the scene's hypotheses
/// the support comparison, NMS and scene consistency. Recognizer::default_stages gives the built-in ones. The
/// hypotheses of the PPF fallback and the merge of one instance's two segments go through the refinement and the
/// verifier too; the turns about a symmetry axis (resolve_turn) run the built-in ICP and verifier. Three decisions
/// keep the built-in checks with the Recognizer's parameters, whatever the validators: the PPF fallback runs where
/// no hypothesis of the candidate passes the free-space and support-plane checks, a refined pose that repeats a
/// valid earlier one clear of free space is not verified again (skip_duplicate_groups), and a merged pose must pass
/// the colour veto.
template <class DbIndex, class PointIndex>
struct RecognizerStages {
  /// segment -> its candidate objects, best first (databases: one per descriptor type, 0 = primary)
  std::function<std::vector<CoarseCandidate>(const SceneSegment&, const std::vector<const FeatureDatabase<DbIndex>*>&,
                                             const StageContext&)>
      coarse;
  /// one descriptor type's scene descriptors against the candidate's surfaces of that type -> correspondences
  /// (Correspondence::query: the segment's row, model: the database's row)
  std::function<std::vector<Correspondence>(const FeatureDatabase<DbIndex>&, DescriptorView,
                                            const std::vector<std::size_t>&, const MatchParams&, const StageContext&)>
      matching;
  /// the candidate's pooled correspondences with their scene and model keypoints (column k: pair k) -> groups,
  /// largest first
  std::function<std::vector<CorrespondenceGroup>(const std::vector<Correspondence>&, const Eigen::Matrix3Xf&,
                                                 const Eigen::Matrix3Xf&, const StageContext&)>
      grouping;
  /// a group's model and scene keypoints -> the pose model -> scene, with its inliers among the pairs
  std::function<RansacResult(const Eigen::Matrix3Xf&, const Eigen::Matrix3Xf&, const StageContext&)> pose;
  /// segment points, model, starting pose segment -> model, anchors (never null: RANSAC's inlier pairs with weight
  /// RecognizerParams::icp_anchor_weight; no columns for a PPF pose or after a turn) -> the refined pose
  std::function<IcpResult(const Eigen::Matrix3Xf&, const IndexedCloud<PointIndex>&, const Eigen::Matrix4f&,
                          const IcpAnchors*, const StageContext&)>
      refinement;
  /// model, segment, pose model -> scene -> score and inlier ratios (where the scene has several segments the
  /// Recognizer then raises model_inlier_ratio to the share that all of them explain)
  std::function<VerificationResult(const IndexedCloud<PointIndex>&, const IndexedCloud<PointIndex>&,
                                   const Eigen::Matrix4f&, const StageContext&)>
      verifier;
  /// run in order on every hypothesis that passes the score and model-inlier checks; the first that fails drops it
  std::vector<Validator<PointIndex>> validators;
  /// Then on the scene's hypotheses that passed, in this order: each takes them and gives those that stand (the
  /// explanation records the others at Stage::outsupported, nms, consistency). A step that sorts them sorts indices
  /// (as detail::sort_by_score does): std::stable_sort's buffer is not aligned for a Detection's Eigen members.
  using SceneStep = std::function<std::vector<Detection>(std::vector<Detection>, const SceneInput&)>;
  SceneStep support;      ///< competing poses of one instance
  SceneStep nms;          ///< duplicates
  SceneStep consistency;  ///< overlaps, and one instance in two segments
};

}  // namespace c2f
