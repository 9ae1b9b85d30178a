#pragma once
/// @file
/// The coarse-to-fine pipeline on one scene that is already split into segments with keypoints and
/// descriptors: coarse (LNBNN over the merged index, voting), fine (descriptor matching, match-number
/// check, geometric consistency grouping, Umeyama inside RANSAC, ICP), validation (normal-histogram
/// verifier with inlier ratios, non-maximum suppression, scene consistency). Headers print nothing:
/// progress goes through an optional callback.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "c2f/core/descriptors.hpp"
#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/detail/random.hpp"
#include "c2f/core/detail/timer.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/pose.hpp"
#include "c2f/core/traits.hpp"
#include "c2f/core/types.hpp"
#include "c2f/pipeline/detection.hpp"
#include "c2f/pipeline/explanation.hpp"
#include "c2f/pipeline/model_structures.hpp"
#include "c2f/pipeline/stages.hpp"
#include "c2f/recognition/geometric_consistency.hpp"
#include "c2f/recognition/matching.hpp"
#include "c2f/recognition/voting.hpp"
#include "c2f/registration/icp.hpp"
#include "c2f/registration/ppf.hpp"
#include "c2f/registration/ransac.hpp"
#include "c2f/registration/revolution.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/feature_database.hpp"
#include "c2f/search/indexed_cloud.hpp"
#include "c2f/search/kdtree_index.hpp"
#include "c2f/search/lnbnn.hpp"
#include "c2f/verification/free_space.hpp"
#include "c2f/verification/normal_histogram.hpp"
#include "c2f/verification/scene_consistency.hpp"

namespace c2f {

/// Builds a SceneSegment from any cloud types (the surface cloud must have normals) and features.
/// @throws c2f::invalid_argument when keypoints and descriptors differ in number or a value is NaN/inf
template <class SurfaceCloud, class KeypointCloud, class Features>
SceneSegment make_segment(const SurfaceCloud& surface, const KeypointCloud& keypoints, const Features& descriptors) {
  static_assert(traits::has_normals_v<SurfaceCloud>, "c2f::make_segment: the surface cloud needs normals");
  SceneSegment s;
  const std::size_t n = traits::size(surface), k = traits::size(keypoints);
  detail::require(k == traits::num_features(descriptors), "make_segment: ", k, " keypoints but ",
                  traits::num_features(descriptors), " descriptors");
  s.points.resize(3, Eigen::Index(n));
  s.normals.resize(3, Eigen::Index(n));
  for (std::size_t i = 0; i < n; ++i) {
    s.points.col(Eigen::Index(i)) = traits::point(surface, i);
    s.normals.col(Eigen::Index(i)) = traits::normal(surface, i);
  }
  s.keypoints.resize(3, Eigen::Index(k));
  for (std::size_t i = 0; i < k; ++i) s.keypoints.col(Eigen::Index(i)) = traits::point(keypoints, i);
  s.descriptors = copy_descriptors(descriptors, "make_segment");
  return s;
}

/// A progress event of recognize(); callbacks are called one at a time, possibly from worker threads.
struct RecognitionEvent {
  std::size_t segment = 0;       ///< segment index
  std::size_t num_segments = 0;  ///< segments in the scene
  const char* stage = "";        ///< "coarse", "fine", "done"
  std::size_t hypotheses = 0;    ///< hypotheses of this segment so far
};
using RecognitionCallback = std::function<void(const RecognitionEvent&)>;

/// Parameters of the whole pipeline, one struct per stage.
struct RecognizerParams {
  LnbnnParams lnbnn;                ///< coarse: candidate surfaces
  VotingParams voting;              ///< coarse: candidate objects per segment
  MatchParams matching;             ///< fine: descriptor threshold, ratio test, match-number check
  GroupingParams grouping;          ///< fine: geometric consistency
  RansacParams ransac;              ///< fine: Umeyama inside RANSAC (its seed is the pipeline's base seed)
  IcpParams icp;                    ///< fine: refinement of the segment onto the model
  VerificationParams verification;  ///< validation: normal histograms and inlier ratios
  NmsParams nms;                    ///< validation: duplicates
  /// A group's RANSAC pose that is already a duplicate (nms) of a refined hypothesis of the segment is not refined
  /// (ICP, verifier, turns): it would converge onto that pose and be dropped as its duplicate. Nor is a hypothesis
  /// verified whose ICP pose (Detection::T_refined) repeats an earlier one's of the same kind (both from descriptor
  /// correspondences, or both from point pair features): the same pose, or for a model with an axis of near symmetry
  /// the same pose or the same axis where the earlier one was valid and clear of free space, so that it tried the
  /// turns about that axis with the same evidence. The later groups of a well-seen object mostly are such poses
  /// (docs/benchmarks.md has what it saves); false refines and verifies them all.
  bool skip_duplicate_groups = true;
  SceneConsistencyParams consistency;  ///< validation: overlapping hypotheses
  double min_score = 0.3;              ///< detections scoring less are dropped, in [0, 1]
  /// RANSAC inliers must be at least this share of the segment's keypoints, in [0, 1]: a chance group of
  /// a few consistent matches on a look-alike shape is not a detection. Descriptors that repeat less
  /// between views need less: a model trained from many views matches a segment sparsely, so the PCL
  /// workflow uses 0.02 with the free-space check (docs/concepts.md has the figures).
  double min_keypoint_support = 0.1;
  /// ICP keeps RANSAC's inlier keypoint pairs as anchors with this share of the total weight (see
  /// IcpAnchors): they pin the rotation of symmetric shapes that the surface leaves loose; 0 = off.
  double icp_anchor_weight = 0.1;
  /// The segment must explain at least this share of the posed model's visible points, in [0, 1]: a small
  /// segment fitted by a corner of a large model is not that model (occlusion lowers the share, so keep
  /// it well below 1 - expected occlusion).
  double min_model_inlier_ratio = 0.2;
  /// With a depth image given to recognize(): hypotheses whose visible model points the sensor sees
  /// through (measured depth behind them) more often than this are dropped, in [0, 1].
  double max_free_space_violation = 0.1;
  /// With colours on both sides: a detection whose print correlates less than this with the segment's colours
  /// is dropped, in [-1, 1] (-1: off). At 0 a print that is anti-correlated at all contradicts the pose:
  /// unrelated placements of a print correlate about 0, true poses above it (docs/concepts.md, "The colour
  /// check", has the figures). A print that hardly varies passes.
  double colour_veto = 0.0;
  FreeSpaceParams free_space;
  /// With a support plane given to recognize() (the table the objects stand on): hypotheses with more than
  /// this share of their model points below it, by more than `plane_tolerance`, are dropped (an object does
  /// not sink into its table), in [0, 1].
  double max_below_plane = 0.1;
  float plane_tolerance = 0.01f;  ///< [m], > 0
  /// Near surfaces of revolution (a mug): the recognizer finds each model's axis (find_revolution_axis) and
  /// tries every turn of a valid hypothesis about it (resolve_turn). A turn's fit is the scene inlier ratio
  /// less the free-space violations where recognize() has a depth image (else plus the model inlier ratio);
  /// of the turns within `margin` of the best fit, the one the candidate's descriptor correspondences agree
  /// with best is refined by ICP and replaces the hypothesis if it is still plausible and still valid
  /// (min_score, min_model_inlier_ratio). RANSAC's rotation about such an axis rests on a few keypoint pairs,
  /// and the verifier's score alone cannot tell a mug turned about its axis from the right one; where its
  /// handle is seen, or where a wrong handle would hide the table, can. turns = 0: off.
  RevolutionParams revolution;
  /// Competing poses of one instance: a hypothesis is dropped when another of the same object overlaps it
  /// (bounding boxes, consistency.min_overlap) in a pose that is not a duplicate (nms), scores at most
  /// support_margin below it, and has at least support_ratio times its RANSAC inliers. The verifier cannot
  /// tell a mug turned about its axis from the right one (a wrong turn may score higher); the descriptors can.
  /// 0: off (the default; the tool turns it on, 0.1, for databases with SIFT, where it helps; docs/concepts.md,
  /// "Competing poses of one instance", has the figures).
  double support_margin = 0.0;
  double support_ratio = 1.5;  ///< >= 1
  /// Pose hypotheses from point pair features (PpfModel, Drost et al. 2010) for the first `ppf_candidates`
  /// candidate objects of each segment (0: off), where the descriptor correspondences gave the candidate no
  /// acceptable pose (valid, and passing the free-space and support-plane checks). They need no descriptor that
  /// repeats between the training views and the scene, only the segment's points and normals: what finds
  /// colourless boxes and cans that a local descriptor sees as planes and cylinders.
  std::size_t ppf_candidates = 0;
  PpfParams ppf;
  /// A point-pair-feature pose has no descriptor correspondence behind it, only its fit: it needs at least this
  /// verifier score (and min_score), in [0, 1], between the scores of false and true PPF poses
  /// (docs/real_data.md has them).
  double ppf_min_score = 0.5;
  /// threads (0 = all cores); results never depend on it. The Recognizer shares them out (StageContext::threads: one
  /// per segment where several segments run at once): the num_threads fields of the stages' own parameters are not
  /// read, and RansacParams::seed only as the base seed of every group's own.
  std::size_t num_threads = 0;
};

/// Owns a trained database and the dense model of each object, and recognises objects in segmented
/// scenes. `recognize` is const and may be called from several threads at once.
/// @tparam DbIndex    the index of the merged descriptor database (coarse stage)
/// @tparam PointIndex the 3-D index of model and segment points (ICP, verification)
/// @tparam MatchIndex the index built over a candidate's descriptors (fine-stage matching)
template <class DbIndex, class PointIndex = KdTreeIndex, class MatchIndex = BruteForceIndex>
class Recognizer {
 public:
  using Params = RecognizerParams;

  /// @param db     the trained database (moved in)
  /// @param models dense model of each object, model frame with normals, by object id; empty to use
  ///               the database keypoints (which then need normals)
  /// @throws c2f::invalid_argument when models has the wrong size, a model is empty, has NaN or zero normals,
  ///         or the database has no normals and no models are given
  /// @param made   PPF tables and revolution axes made before over the same models (e.g. stored with the database
  ///               at training): used where they were made with the parameters `params` has
  ///               (ModelStructures::ppf_fits, axes_fit), made here where not
  explicit Recognizer(FeatureDatabase<DbIndex> db, const std::vector<PointNormalCloud>& models = {},
                      const Params& params = {}, ModelStructures made = {})
      : db_(std::move(db)), params_(params) {
    const char* fn = "Recognizer: ";
    detail::require(db_.size() > 0, fn, "the database is empty");
    detail::require(models.empty() || models.size() == db_.num_objects(), fn, "models has ", models.size(),
                    " entries but the database has ", db_.num_objects(), " objects");
    detail::require(!models.empty() || db_.has_normals(), fn,
                    "no dense models were given and the database keypoints have no normals");
    detail::require(params.min_score >= 0.0 && params.min_score <= 1.0, fn, "min_score must be in [0, 1]");
    detail::require(params.ppf_min_score >= 0.0 && params.ppf_min_score <= 1.0, fn, "ppf_min_score must be in [0, 1]");
    detail::require(params.min_keypoint_support >= 0.0 && params.min_keypoint_support <= 1.0, fn,
                    "min_keypoint_support must be in [0, 1]");
    detail::require(params.icp_anchor_weight >= 0.0, fn, "icp_anchor_weight must be >= 0");
    detail::require(params.min_model_inlier_ratio >= 0.0 && params.min_model_inlier_ratio <= 1.0, fn,
                    "min_model_inlier_ratio must be in [0, 1]");
    detail::require(params.max_free_space_violation >= 0.0 && params.max_free_space_violation <= 1.0, fn,
                    "max_free_space_violation must be in [0, 1]");
    detail::require(params.colour_veto >= -1.0 && params.colour_veto <= 1.0, fn, "colour_veto must be in [-1, 1]");
    detail::require(params.free_space.tolerance > 0.0f && params.free_space.window >= 0, fn,
                    "free_space tolerance must be > 0 and window >= 0");
    detail::require(params.max_below_plane >= 0.0 && params.max_below_plane <= 1.0 && params.plane_tolerance > 0.0f, fn,
                    "max_below_plane must be in [0, 1] and plane_tolerance > 0");
    detail::require(params.support_margin >= 0.0 && params.support_ratio >= 1.0, fn,
                    "support_margin must be >= 0 and support_ratio >= 1");
    for (std::size_t o = 0; o < db_.num_objects(); ++o) {
      if (!models.empty()) {
        detail::require(models[o].points.cols() > 0, fn, "the model of '", db_.object_name(o), "' is empty");
        detail::require(models[o].normals.cols() == models[o].points.cols(), fn, "the model of '", db_.object_name(o),
                        "' needs one normal per point");
        models_.emplace_back(models[o].points, models[o].normals);
      } else {
        const auto [first, count] = db_.object_rows(o);
        detail::require(count > 0, fn, "object '", db_.object_name(o), "' has no keypoints");
        models_.emplace_back(db_.points().middleCols(Eigen::Index(first), Eigen::Index(count)),
                             db_.normals().middleCols(Eigen::Index(first), Eigen::Index(count)));
      }
    }
    detail::check_revolution_params(params.revolution, fn);
    const std::vector<double> diameters = model_diameters(models_);
    const bool use_ppf = params.ppf_candidates > 0 && made.ppf_fits(params.ppf, diameters),
               use_axes = params.revolution.turns > 0 && made.axes_fit(params.revolution, models_.size());
    RevolutionParams look_for_axes = params.revolution;
    if (use_axes) look_for_axes.turns = 0;  // they come with `made`
    ModelStructures own = make_model_structures(models_, diameters, params.ppf_candidates > 0 && !use_ppf, params.ppf,
                                                look_for_axes, resolve_threads(params.num_threads));
    ppf_ = std::move(use_ppf ? made.ppf : own.ppf);
    if (use_ppf)
      for (PpfModel& m : ppf_) m.retune(params.ppf);  // the scene side's parameters (the table's are the same)
    axes_ = std::move(use_axes ? made.axes : own.axes);
    if (use_axes)
      for (RevolutionAxis& a : axes_) a.found = a.min_overlap >= params.revolution.min_overlap;
    axes_.resize(models_.size());  // no axis where revolution is off
    stages_ = default_stages(params_);
  }

  using Stages = RecognizerStages<DbIndex, PointIndex>;
  /// The built-in stages with the parameters of `params` (those a Recognizer made with `params` runs): a program
  /// that replaces one stage starts from these (c2f/pipeline/stages.hpp).
  static Stages default_stages(const Params& params) {
    Stages s;
    s.coarse = CoarseStage<DbIndex>{params.lnbnn, params.voting};
    s.matching = MatchingStage<MatchIndex, DbIndex>{};
    s.grouping = GroupingStage{params.grouping};
    s.pose = RansacStage{params.ransac};
    s.refinement = IcpStage<PointIndex>{params.icp};
    s.verifier = VerifierStage<PointIndex>{params.verification};
    s.validators = {{"free space", Stage::free_space,
                     FreeSpaceValidator<PointIndex>{params.free_space, params.max_free_space_violation}},
                    {"support plane", Stage::support_plane,
                     SupportPlaneValidator<PointIndex>{params.max_below_plane, params.plane_tolerance}},
                    {"colour", Stage::colour,
                     ColourValidator<PointIndex>{params.colour_veto, params.verification.inlier_distance,
                                                 params.revolution.max_points}}};
    s.support = SupportStage{SupportParams{params.support_margin, params.support_ratio}, params.nms,
                             params.consistency.min_overlap};
    s.nms = NmsStage{params.nms};
    s.consistency = ConsistencyStage{params.consistency};
    return s;
  }
  /// The stages recognize() runs (default_stages(params()) unless set_stages replaced them).
  const Stages& stages() const { return stages_; }
  /// Replaces the stages, e.g. with stages() where one is changed, wrapped or a validator added.
  /// Not thread-safe: call it before recognize(), not while recognize() runs.
  /// @throws c2f::invalid_argument when a stage, or a validator's check, is empty, or a validator's stage is
  ///         Stage::detected
  void set_stages(Stages stages) {
    const char* fn = "Recognizer::set_stages: ";
    detail::require(bool(stages.coarse), fn, "the coarse stage is empty");
    detail::require(bool(stages.matching), fn, "the matching stage is empty");
    detail::require(bool(stages.grouping), fn, "the grouping stage is empty");
    detail::require(bool(stages.pose), fn, "the pose stage is empty");
    detail::require(bool(stages.refinement), fn, "the refinement stage is empty");
    detail::require(bool(stages.verifier), fn, "the verifier stage is empty");
    for (const auto& v : stages.validators) {
      detail::require(bool(v.check), fn, "the validator '", v.name, "' is empty");
      detail::require(v.stage != Stage::detected, fn, "the validator '", v.name, "' would end hypotheses as detected");
    }
    detail::require(bool(stages.support) && bool(stages.nms) && bool(stages.consistency), fn,
                    "a scene-level stage (support, nms, consistency) is empty");
    stages_ = std::move(stages);
  }

  /// Adds a descriptor type with its own merged database (one index over all its surfaces) over the same
  /// objects, in the same order. Segments then carry its features in SceneSegment::extra, in the order the
  /// types were added. Scene synthesis with several types (docs/concepts.md, "generalized feature vector"):
  /// each type runs LNBNN over its own index and votes on its own; a segment's candidates are the union of
  /// every type's candidates, ranked by the sum of their vote shares (the primary type's order breaks
  /// ties); each candidate is matched with every type (against that type's candidate surfaces of the object,
  /// or, where the type did not vote for it, against its surfaces of the same views as the other types'
  /// candidates) and the correspondences are pooled for grouping, RANSAC and the ICP anchors. A candidate
  /// of the primary type alone is therefore still tried, with at least the same correspondences.
  /// @param matching this type's descriptor threshold and ratio test (its min_matches is not used: the
  ///                 pooled correspondences pass the primary's match-number check)
  /// @return the type's position in SceneSegment::extra
  /// @throws c2f::invalid_argument when the objects differ from the primary database's
  std::size_t add_descriptor_type(FeatureDatabase<DbIndex> db, const MatchParams& matching = {}) {
    const char* fn = "Recognizer::add_descriptor_type: ";
    detail::require(db.num_objects() == db_.num_objects(), fn, "the database has ", db.num_objects(),
                    " objects but the primary has ", db_.num_objects());
    for (std::size_t o = 0; o < db.num_objects(); ++o)
      detail::require(db.object_name(o) == db_.object_name(o), fn, "object ", o, " is '", db.object_name(o),
                      "' but the primary's is '", db_.object_name(o), "'");
    detail::require(matching.ratio > 0.0f && matching.ratio <= 1.0f && matching.max_sq_dist > 0.0f, fn,
                    "matching parameters out of range");
    extra_.push_back({std::move(db), matching});
    return extra_.size() - 1;
  }
  std::size_t num_extra_types() const { return extra_.size(); }
  const FeatureDatabase<DbIndex>& extra_database(std::size_t t) const { return extra_.at(t).db; }

  const FeatureDatabase<DbIndex>& database() const { return db_; }
  const IndexedCloud<PointIndex>& model(std::size_t object) const { return models_.at(object); }
  /// The axis of near rotational symmetry found for an object's model (`found == false`: none, or
  /// RecognizerParams::revolution is off).
  const RevolutionAxis& revolution_axis(std::size_t object) const { return axes_.at(object); }

  /// Gives an object's model its colours: 3 x N RGB in [0, 1], one per point of model(object) (empty: none).
  /// With SceneSegment::colours they decide among the turns about a near-symmetry axis that the shape cannot
  /// tell apart (resolve_turn, TurnEvidence).
  /// Not thread-safe: call it before recognize(), not while recognize() runs.
  /// @throws c2f::invalid_argument on an unknown object, a count other than the model's, or a value outside [0, 1]
  void set_model_colours(std::size_t object, Eigen::Matrix3Xf colours) {
    const char* fn = "Recognizer::set_model_colours: ";
    detail::require(object < models_.size(), fn, "object ", object, " of ", models_.size());
    detail::require(colours.cols() == 0 || std::size_t(colours.cols()) == models_[object].size(), fn, "the model of '",
                    db_.object_name(object), "' has ", models_[object].size(), " points but ", colours.cols(),
                    " colours were given");
    detail::require(colours.allFinite() && (colours.array() >= 0.0f).all() && (colours.array() <= 1.0f).all(), fn,
                    "colours must be in [0, 1]");
    if (model_colours_.size() < models_.size()) model_colours_.resize(models_.size());
    model_colours_[object] = std::move(colours);
  }
  /// An object's model colours (empty: none, or no such object).
  const Eigen::Matrix3Xf& model_colours(std::size_t object) const {
    static const Eigen::Matrix3Xf none;
    return object < model_colours_.size() ? model_colours_[object] : none;
  }
  const Params& params() const { return params_; }

  /// Recognises the objects of one scene.
  /// @param segments the scene's segments (any that are empty are skipped)
  /// @param progress optional callback, called as segments pass the stages
  /// @param depth    optional depth image of the scene (organized scenes): enables the free-space check; measured
  ///                 depths, or the nearest depths over free_space.window (DepthImage::nearest_over)
  /// @param explain  optional: filled with every segment's candidates and every hypothesis' end (why a
  ///                 scene gave what it gave; explanation_text prints it)
  /// @param support_plane optional: the plane (n, d) the objects stand on, n . p + d > 0 above it (scene frame):
  ///                 enables the check of max_below_plane
  /// @return detections by descending score
  /// @throws c2f::invalid_argument when a segment's sizes disagree, its descriptors have the wrong dimension,
  ///         a value is NaN/inf, the depth image holds the nearest depths over another window, or a stage of the
  ///         program's own (set_stages) gives back what the scene does not have (stages.hpp)
  [[nodiscard]] std::vector<Detection> recognize(const std::vector<SceneSegment>& segments,
                                                 const RecognitionCallback& progress = {},
                                                 const DepthImage* depth = nullptr,
                                                 RecognitionExplanation* explain = nullptr,
                                                 const Eigen::Vector4f* support_plane = nullptr) const {
    for (std::size_t s = 0; s < segments.size(); ++s) check_segment(segments[s], s);
    detail::require(!depth || depth->nearest_window == 0 || depth->nearest_window == params_.free_space.window,
                    "Recognizer::recognize: the depth image holds the nearest depths over a window of ",
                    depth ? depth->nearest_window : 0, ", free_space.window is ", params_.free_space.window);
    // every pose's free-space test reads the nearest depth over the window: made once here for the whole scene
    DepthImage nearest;
    if (depth && !depth->empty() && depth->nearest_window == 0 && params_.free_space.window > 0) {
      nearest = depth->nearest_over(params_.free_space.window);
      depth = &nearest;
    }
    const std::size_t threads = resolve_threads(params_.num_threads);
    const std::size_t inner = segments.size() > 1 ? 1 : threads;
    std::vector<std::unique_ptr<IndexedCloud<PointIndex>>> clouds(segments.size());
    std::vector<std::vector<Detection>> per_segment(segments.size());
    const IndexedCloud<PointIndex> scene = scene_cloud(segments);
    std::vector<SegmentRecord> seg_records(explain ? segments.size() : 0);
    std::vector<std::vector<HypothesisRecord>> hyp_records(explain ? segments.size() : 0);
    std::mutex progress_mutex;
    auto report = [&](std::size_t s, const char* stage, std::size_t hyps) {
      if (!progress) return;
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(RecognitionEvent{s, segments.size(), stage, hyps});
    };
    detail::parallel_for(segments.size(), threads, [&](std::size_t s) {
      if (segments[s].points.cols() == 0) return;
      clouds[s] = std::make_unique<IndexedCloud<PointIndex>>(segments[s].points, segments[s].normals);
      per_segment[s] =
          recognize_segment(segments[s], *clouds[s], s, inner, report, depth, explain ? &seg_records[s] : nullptr,
                            explain ? &hyp_records[s] : nullptr, scene.size() > 0 ? &scene : nullptr, support_plane);
      report(s, "done", per_segment[s].size());
    });
    if (explain) gather_records(segments, per_segment, seg_records, hyp_records, *explain);
    HypothesisRecord none;
    auto rec = [&](const Detection& d) -> HypothesisRecord& {
      return explain && d.hypothesis < explain->hypotheses.size() ? explain->hypotheses[d.hypothesis] : none;
    };
    // hypotheses that fail validation go first, so that they cannot suppress a valid one below
    const std::size_t records = explain ? explain->hypotheses.size() : 0;
    std::vector<Detection> all =
        scene_steps(validated(per_segment, segments, depth, support_plane, records, rec), segments, threads, depth,
                    scene.size() > 0 ? &scene : nullptr, records, explain != nullptr, rec);
    std::vector<Detection> out;
    for (auto& d : all) {
      if (!valid(d)) {
        end_invalid(rec(d), d);
        continue;
      }
      HypothesisRecord& h = rec(d);
      h.score = d.score, h.model_inlier_ratio = d.stats.model_inlier_ratio, h.T_scene_model = d.T_scene_model;
      h.stage = Stage::detected;
      h.reason.clear();
      out.push_back(std::move(d));
    }
    return out;
  }

 private:
  using Clock = detail::Clock;
  // every segment's records into `explain`, in segment order, each detection's hypothesis index made global
  static void gather_records(const std::vector<SceneSegment>& segments,
                             std::vector<std::vector<Detection>>& per_segment, std::vector<SegmentRecord>& seg_records,
                             std::vector<std::vector<HypothesisRecord>>& hyp_records, RecognitionExplanation& explain) {
    explain.segments.clear();
    explain.hypotheses.clear();
    for (std::size_t s = 0; s < segments.size(); ++s) {
      if (segments[s].points.cols() == 0) continue;
      const std::size_t offset = explain.hypotheses.size();
      for (auto& d : per_segment[s]) d.hypothesis += offset;
      explain.segments.push_back(std::move(seg_records[s]));
      for (auto& h : hyp_records[s]) explain.hypotheses.push_back(std::move(h));
    }
  }
  // the scene-level steps (support, NMS, consistency) on the validated hypotheses; those they drop end in their
  // records (`records`: the explanation's hypotheses, 0 without one)
  template <class Rec>
  std::vector<Detection> scene_steps(std::vector<Detection> all, const std::vector<SceneSegment>& segments,
                                     std::size_t threads, const DepthImage* depth,
                                     const IndexedCloud<PointIndex>* scene, std::size_t records, bool explain,
                                     Rec& rec) const {
    const SceneInput scene_in{[&](std::size_t object) {
                                detail::require(object < models_.size(), "Recognizer: no object ", object);
                                return models_[object].box();
                              },
                              [&](const Detection& kept, const Detection& weaker) {
                                check_given(kept, segments.size(), records, "a scene step");
                                check_given(weaker, segments.size(), records, "a scene step");
                                detail::require(kept.object == weaker.object,
                                                "Recognizer: a scene step merged hypotheses of two objects");
                                return merge_detections(kept, weaker, segments, threads, depth, scene);
                              }};
    auto checked = [&](std::vector<Detection> v, const char* step) {
      for (const Detection& d : v) check_given(d, segments.size(), records, step);
      return v;
    };
    std::vector<Detection> before = explain ? all : std::vector<Detection>{};
    all = checked(stages_.support(std::move(all), scene_in), "the support step");
    if (explain) end_dropped(before, all, Stage::outsupported, "a competing pose with more RANSAC inliers: ", rec);
    if (explain) before = all;
    all = checked(stages_.nms(std::move(all), scene_in), "the nms step");
    if (explain) end_dropped(before, all, Stage::nms, "a duplicate of ", rec);
    if (explain) before = all;
    all = checked(stages_.consistency(std::move(all), scene_in), "the consistency step");
    if (explain) end_dropped(before, all, Stage::consistency, "overlaps (or merged into) ", rec);
    return all;
  }
  // the hypotheses of every segment that pass validation (score and model inliers, then the validators: by default
  // free space, the support plane, colour); the others end in their records (`rec`: a detection's record)
  template <class Rec>
  std::vector<Detection> validated(std::vector<std::vector<Detection>>& per_segment,
                                   const std::vector<SceneSegment>& segments, const DepthImage* depth,
                                   const Eigen::Vector4f* support_plane, std::size_t records, Rec& rec) const {
    std::vector<Detection> all;
    for (auto& v : per_segment)
      for (auto& d : v) {
        if (!valid(d)) {
          end_invalid(rec(d), d);
          continue;
        }
        const ValidationInput<PointIndex> in{segments, models_[d.object], model_colours(d.object), depth,
                                             support_plane};
        std::string why;
        const Validator<PointIndex>* failed = nullptr;
        const std::size_t object = d.object;
        for (const Validator<PointIndex>& validator : stages_.validators) {
          why.clear();
          const bool passed = validator.check(d, in, why);
          check_given(d, segments.size(), records, "a validator");
          detail::require(d.object == object, "Recognizer: a validator changed the hypothesis' object");
          if (!passed) {
            failed = &validator;
            break;
          }
        }
        HypothesisRecord& h = rec(d);
        h.free_space_violation = d.stats.free_space_violation;
        h.colour_correlation = d.stats.colour_correlation;
        if (failed) {
          h.stage = failed->stage;
          h.reason = failed->stage == Stage::validator ? failed->name + ": " + why : why;
          continue;
        }
        all.push_back(std::move(d));
      }
    return all;
  }
  // the hypotheses a step dropped end at that step, beside the best kept one of the same object (NMS, support) or
  // the nearest kept one (consistency)
  template <class Rec>
  static void end_dropped(const std::vector<Detection>& before, const std::vector<Detection>& after, Stage stage,
                          const char* why, Rec& rec) {
    for (const Detection& b : before) {
      if (std::any_of(after.begin(), after.end(), [&](const Detection& a) { return a.hypothesis == b.hypothesis; }))
        continue;
      const Detection* by = nullptr;
      auto dist = [&](const Detection& a) {
        return (a.T_scene_model.topRightCorner<3, 1>() - b.T_scene_model.topRightCorner<3, 1>()).norm();
      };
      for (const Detection& a : after)
        if (stage == Stage::consistency ? (!by || dist(a) < dist(*by))
                                        : (a.object == b.object && (!by || a.score > by->score)))
          by = &a;
      close_record(rec(b), stage, why, by ? by->name : std::string("?"), " (score ", by ? by->score : 0.0, ")");
    }
  }
  template <class... Parts>
  static void close_record(HypothesisRecord& h, Stage stage, const Parts&... parts) {
    h.stage = stage;
    h.reason = detail::reason_text(parts...);
  }
  void end_invalid(HypothesisRecord& h, const Detection& d) const {
    h.score = d.score, h.model_inlier_ratio = d.stats.model_inlier_ratio, h.T_scene_model = d.T_scene_model;
    if (d.score < min_score_of(d))
      close_record(h, Stage::score, "score ", d.score, d.stats.ppf_votes > 0 ? " < ppf_min_score " : " < min_score ",
                   min_score_of(d));
    else
      close_record(h, Stage::model_inliers, "model inliers ", d.stats.model_inlier_ratio, " < min_model_inlier_ratio ",
                   params_.min_model_inlier_ratio);
  }
  // a hypothesis a stage of the program's own gave back or changed: an object, segments and a pose the scene has
  // (`records`: the explanation's hypotheses, 0 without one; d.hypothesis indexes them or is invalid_index)
  void check_given(const Detection& d, std::size_t num_segments, std::size_t records, const char* who) const {
    const char* fn = "Recognizer: ";
    detail::require(d.hypothesis == invalid_index || d.hypothesis < records, fn, who,
                    " gave a hypothesis whose record ", d.hypothesis, " does not exist");
    detail::require(d.object < models_.size(), fn, who, " gave a hypothesis of object ", d.object, " of ",
                    models_.size());
    detail::require(!d.segments.empty(), fn, who, " gave a hypothesis of no segment");
    for (std::size_t s : d.segments)
      detail::require(s < num_segments, fn, who, " gave a hypothesis of segment ", s, " of ", num_segments);
    detail::require(d.T_scene_model.allFinite() && std::isfinite(d.score), fn, who,
                    " gave a hypothesis with a NaN or infinite pose or score");
  }
  void check_segment(const SceneSegment& s, std::size_t i) const {
    const char* fn = "Recognizer::recognize: ";
    detail::require(s.normals.cols() == s.points.cols(), fn, "segment ", i, " has ", s.points.cols(), " points but ",
                    s.normals.cols(), " normals");
    detail::require(std::size_t(s.descriptors.rows()) == std::size_t(s.keypoints.cols()), fn, "segment ", i, " has ",
                    s.keypoints.cols(), " keypoints but ", s.descriptors.rows(), " descriptors");
    detail::require(s.descriptors.rows() == 0 || std::size_t(s.descriptors.cols()) == db_.dim(), fn, "segment ", i,
                    " has descriptors of dimension ", s.descriptors.cols(), " but the database has ", db_.dim());
    detail::require(s.points.allFinite() && s.normals.allFinite() && s.keypoints.allFinite(), fn, "segment ", i,
                    " has a NaN or infinite point or normal");
    detail::require(s.descriptors.allFinite(), fn, "segment ", i, " has a NaN or infinite descriptor");
    detail::require(s.colours.cols() == 0 || s.colours.cols() == s.points.cols(), fn, "segment ", i, " has ",
                    s.points.cols(), " points but ", s.colours.cols(), " colours");
    detail::require(s.colours.allFinite() && (s.colours.array() >= 0.0f).all() && (s.colours.array() <= 1.0f).all(), fn,
                    "segment ", i, " has a colour outside [0, 1]");
    detail::require(s.extra.size() <= extra_.size(), fn, "segment ", i, " has features of ", s.extra.size(),
                    " extra descriptor types but the recognizer has ", extra_.size());
    for (std::size_t t = 0; t < s.extra.size(); ++t) {
      const SegmentFeatures& f = s.extra[t];
      detail::require(std::size_t(f.descriptors.rows()) == std::size_t(f.keypoints.cols()), fn, "segment ", i,
                      ", extra type ", t, ": ", f.keypoints.cols(), " keypoints but ", f.descriptors.rows(),
                      " descriptors");
      detail::require(f.descriptors.rows() == 0 || std::size_t(f.descriptors.cols()) == extra_[t].db.dim(), fn,
                      "segment ", i, ", extra type ", t, ": descriptors of dimension ", f.descriptors.cols(),
                      " but its database has ", extra_[t].db.dim());
      detail::require(f.keypoints.allFinite() && f.descriptors.allFinite(), fn, "segment ", i, ", extra type ", t,
                      ": a NaN or infinite keypoint or descriptor");
    }
  }

  using Candidate = CoarseCandidate;
  // the database of every descriptor type (0 = primary), as the coarse stage takes them
  std::vector<const FeatureDatabase<DbIndex>*> type_dbs() const {
    std::vector<const FeatureDatabase<DbIndex>*> out{&db_};
    for (const ExtraType& e : extra_) out.push_back(&e.db);
    return out;
  }
  const FeatureDatabase<DbIndex>& type_db(std::size_t t) const { return t == 0 ? db_ : extra_[t - 1].db; }

  // what the steps of one segment's recognition share
  struct SegmentContext {
    const SceneSegment& seg;
    const IndexedCloud<PointIndex>& cloud;
    std::size_t s, threads;
    std::size_t support_base;  // the keypoints min_keypoint_support counts
    const DepthImage* depth;
    SegmentRecord* srec;
    std::vector<HypothesisRecord>* hrec;
    const IndexedCloud<PointIndex>* scene;
    const Eigen::Vector4f* plane;
  };

  // what a fine stage of the ci-th candidate (object) of the segment is told
  StageContext stage_context(const SegmentContext& ctx, std::size_t object, std::size_t ci) const {
    StageContext sc;
    sc.segment = ctx.s, sc.object = object, sc.candidate = ci, sc.threads = ctx.threads;
    sc.axis = &axes_[object];
    return sc;
  }

  // one candidate's correspondences of every descriptor type, pooled: pair k is (Q.col(k), M.col(k))
  struct CandidateMatches {
    std::vector<Correspondence> matches;
    Eigen::Matrix3Xf Q, M;  // scene and model keypoints
    std::size_t candidate_surfaces = 0, extra_matches = 0;
  };

  CandidateMatches candidate_matches(const SegmentContext& ctx, std::size_t ci, const Candidate& cand) const {
    CandidateMatches cm;
    std::vector<Eigen::Vector3f> scene_pts, model_pts;
    for (std::size_t t = 0; t < 1 + extra_.size(); ++t) {
      const DescriptorMatrix* d = segment_descriptors(ctx.seg, t);
      if (!d || d->rows() == 0 || cand.surfaces[t].empty()) continue;
      const Eigen::Matrix3Xf& kp = t == 0 ? ctx.seg.keypoints : ctx.seg.extra[t - 1].keypoints;
      const MatchParams& mp = t == 0 ? params_.matching : extra_[t - 1].matching;
      StageContext sc = stage_context(ctx, cand.object, ci);
      sc.type = t;
      cm.candidate_surfaces += cand.surfaces[t].size();
      for (const Correspondence& c : stages_.matching(type_db(t), make_view(*d), cand.surfaces[t], mp, sc)) {
        detail::require(c.query < std::size_t(d->rows()) && c.model < type_db(t).size() && std::isfinite(c.sq_dist),
                        "Recognizer: the matching stage gave a pair outside the segment's or the database's rows, "
                        "or a NaN distance");
        cm.matches.push_back({cm.matches.size(), cm.matches.size(), c.sq_dist});
        scene_pts.push_back(kp.col(Eigen::Index(c.query)));
        model_pts.push_back(type_db(t).points().col(Eigen::Index(c.model)));
        cm.extra_matches += t > 0;
      }
    }
    cm.Q.resize(3, Eigen::Index(cm.matches.size()));
    cm.M.resize(3, Eigen::Index(cm.matches.size()));
    for (std::size_t k = 0; k < cm.matches.size(); ++k)
      cm.Q.col(Eigen::Index(k)) = scene_pts[k], cm.M.col(Eigen::Index(k)) = model_pts[k];
    return cm;
  }

  // a hypothesis of a candidate in a segment, before its pose
  Detection new_detection(const SegmentContext& ctx, const Candidate& cand, const CandidateMatches& cm) const {
    Detection d;
    d.object = cand.object;
    d.name = db_.object_name(cand.object);
    d.segments = {ctx.s};
    d.stats.candidate_surfaces = cm.candidate_surfaces;
    d.stats.vote_share = cand.vote_share;
    d.stats.matches = cm.matches.size();
    return d;
  }

  // point-pair-feature hypotheses for the ci-th candidate where its descriptors gave no acceptable pose (none of
  // out[first_of_candidate...] passes validation)
  void ppf_fallback(const SegmentContext& ctx, std::size_t ci, const Candidate& cand, const CandidateMatches& cm,
                    std::size_t first_of_candidate, StageTimings& tm, CandidateRecord* crec,
                    std::vector<Detection>& out) const {
    if (ci >= params_.ppf_candidates || cand.object >= ppf_.size() || ppf_[cand.object].size() == 0) return;
    for (std::size_t k = first_of_candidate; k < out.size(); ++k) {
      Detection probe = out[k];
      if (valid(probe) && free_space_ok(probe, ctx.depth) && plane_ok(probe, ctx.plane)) return;
    }
    const auto t0 = Clock::now();
    const std::vector<PpfHypothesis> ph = ppf_[cand.object].hypotheses(ctx.seg.points, ctx.seg.normals);
    tm.ransac_ms = detail::ms_since(t0);
    for (std::size_t pi = 0; pi < ph.size(); ++pi) {
      Detection d = new_detection(ctx, cand, cm);
      d.stats.ppf_votes = ph[pi].votes;
      d.T_scene_model = ph[pi].T_scene_model;
      HypothesisRecord h;
      if (ctx.hrec) {
        h.segment = ctx.s, h.object = cand.object, h.group = pi, h.name = d.name + " (ppf)";
        h.T_scene_model = d.T_scene_model;
        if (crec) ++crec->hypotheses;
      }
      TurnEvidence evidence;
      evidence.depth = ctx.depth;
      evidence.free_space = params_.free_space;
      with_colours(evidence, ctx.seg.colours, cand.object);
      if (refine_and_verify(d, ctx.seg.points, ctx.cloud, ctx.threads, tm, evidence, ctx.scene, &out)) {
        d.timings = tm;
        keep_hypothesis(std::move(d), std::move(h), out, ctx.hrec);
      } else {
        drop_refined_duplicate(d, std::move(h), ctx.hrec);
      }
    }
  }

  // the gi-th correspondence group of the ci-th candidate: Umeyama inside RANSAC, the keypoint-support check, then
  // refinement and verification (refine_and_verify); the hypothesis joins `out` (keep_hypothesis) or is recorded
  void group_hypothesis(const SegmentContext& ctx, std::size_t ci, std::size_t gi, const Candidate& cand,
                        const CandidateMatches& cm, const std::vector<std::size_t>& members, StageTimings& tm,
                        CandidateRecord* crec, std::vector<Detection>& out) const {
    Eigen::Matrix3Xf src(3, Eigen::Index(members.size())), dst(3, Eigen::Index(members.size()));
    for (std::size_t k = 0; k < members.size(); ++k) {
      src.col(Eigen::Index(k)) = cm.M.col(Eigen::Index(members[k]));
      dst.col(Eigen::Index(k)) = cm.Q.col(Eigen::Index(members[k]));
    }
    const auto t0 = Clock::now();
    StageContext sc = stage_context(ctx, cand.object, ci);
    sc.group = gi;
    sc.seed = detail::SplitMix64(params_.ransac.seed, (std::uint64_t(ctx.s) << 32) ^ (ci << 16) ^ gi).next();
    const RansacResult rr = stages_.pose(src, dst, sc);
    for (std::size_t k : rr.inliers)
      detail::require(k < members.size(), "Recognizer: the pose stage gave inlier ", k, " of ", members.size(),
                      " pairs");
    detail::require(!rr.converged || (rr.T_target_source.allFinite() && rr.num_inliers == rr.inliers.size()),
                    "Recognizer: the pose stage gave a NaN pose, or num_inliers other than its inliers");
    tm.ransac_ms = detail::ms_since(t0);
    const double support = params_.min_keypoint_support * double(ctx.support_base);
    const std::size_t required = std::size_t(std::ceil(support - 1e-9));
    HypothesisRecord h;
    if (ctx.hrec) {
      h.segment = ctx.s, h.object = cand.object, h.group = gi, h.name = db_.object_name(cand.object);
      h.group_size = members.size(), h.ransac_inliers = rr.num_inliers, h.required_inliers = required;
      h.T_scene_model = rr.T_target_source;
      if (crec) ++crec->hypotheses;
    }
    if (!rr.converged || double(rr.num_inliers) < support) {
      if (ctx.hrec) {
        if (!rr.converged)
          close_record(h, Stage::ransac, "no consensus among ", members.size(), " pairs");
        else
          close_record(h, Stage::keypoint_support, rr.num_inliers, " RANSAC inliers < ", required,
                       " (min_keypoint_support ", params_.min_keypoint_support, " of ", ctx.support_base,
                       " keypoints)");
        ctx.hrec->push_back(std::move(h));
      }
      return;
    }
    if (params_.skip_duplicate_groups && duplicate_of(cand.object, rr.T_target_source, out)) {
      if (ctx.hrec) {
        close_record(h, Stage::duplicate,
                     "RANSAC's pose is that of an earlier hypothesis of the segment (not refined)");
        ctx.hrec->push_back(std::move(h));
      }
      return;
    }
    Detection d = new_detection(ctx, cand, cm);
    d.stats.extra_matches = cm.extra_matches;
    d.stats.group_size = members.size();
    d.stats.ransac_iterations = rr.iterations;
    d.stats.ransac_inliers = rr.num_inliers;
    d.T_scene_model = rr.T_target_source;
    IcpAnchors anchors;  // scene keypoint -> model keypoint, as ICP maps the segment onto the model
    anchors.weight = params_.icp_anchor_weight;
    anchors.source.resize(3, Eigen::Index(rr.inliers.size()));
    anchors.target.resize(3, Eigen::Index(rr.inliers.size()));
    for (std::size_t k = 0; k < rr.inliers.size(); ++k) {
      anchors.source.col(Eigen::Index(k)) = dst.col(Eigen::Index(rr.inliers[k]));
      anchors.target.col(Eigen::Index(k)) = src.col(Eigen::Index(rr.inliers[k]));
    }
    d.anchors = std::move(anchors);
    TurnEvidence evidence;
    evidence.depth = ctx.depth;
    evidence.free_space = params_.free_space;
    evidence.scene_keypoints = &cm.Q;
    evidence.model_keypoints = &cm.M;
    with_colours(evidence, ctx.seg.colours, cand.object);
    if (!refine_and_verify(d, ctx.seg.points, ctx.cloud, ctx.threads, tm, evidence, ctx.scene, &out))
      return drop_refined_duplicate(d, std::move(h), ctx.hrec);
    d.timings = tm;
    keep_hypothesis(std::move(d), std::move(h), out, ctx.hrec);
  }

  // One segment: the coarse stage's candidates, then per candidate its matches, the match-number check, the
  // geometric-consistency groups and a hypothesis per group, with PPF hypotheses where those give no valid pose.
  template <class Report>
  std::vector<Detection> recognize_segment(const SceneSegment& seg, const IndexedCloud<PointIndex>& cloud,
                                           std::size_t s, std::size_t threads, Report& report, const DepthImage* depth,
                                           SegmentRecord* srec, std::vector<HypothesisRecord>* hrec,
                                           const IndexedCloud<PointIndex>* scene, const Eigen::Vector4f* plane) const {
    std::vector<Detection> out;
    std::size_t num_keypoints = std::size_t(seg.keypoints.cols());
    for (const auto& f : seg.extra) num_keypoints += std::size_t(f.keypoints.cols());
    if (srec) {
      srec->segment = s;
      srec->points = std::size_t(seg.points.cols());
      srec->keypoints = num_keypoints;
    }
    if (num_keypoints == 0) return out;
    // min_keypoint_support counts the primary type's keypoints (so extra types never raise the bar for
    // a pose the primary alone supports), or all of them when the primary has none
    const std::size_t support_base = seg.keypoints.cols() > 0 ? std::size_t(seg.keypoints.cols()) : num_keypoints;
    const SegmentContext ctx{seg, cloud, s, threads, support_base, depth, srec, hrec, scene, plane};
    StageTimings base;
    auto t0 = Clock::now();
    StageContext coarse_ctx;
    coarse_ctx.segment = s, coarse_ctx.threads = threads;
    const std::vector<Candidate> candidates = stages_.coarse(seg, type_dbs(), coarse_ctx);
    for (const Candidate& c : candidates) {
      detail::require(c.object < db_.num_objects() && c.surfaces.size() == 1 + extra_.size(),
                      "Recognizer: the coarse stage gave object ", c.object, " of ", db_.num_objects(), " with ",
                      c.surfaces.size(), " surface lists for ", 1 + extra_.size(), " descriptor types");
      for (std::size_t t = 0; t < c.surfaces.size(); ++t)
        for (std::size_t k : c.surfaces[t])
          detail::require(k < type_db(t).num_surfaces(), "Recognizer: the coarse stage gave surface ", k, " of ",
                          type_db(t).num_surfaces());
    }
    base.coarse_ms = detail::ms_since(t0);
    report(s, "coarse", 0);
    for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
      const Candidate& cand = candidates[ci];
      StageTimings tm = base;
      t0 = Clock::now();
      const CandidateMatches cm = candidate_matches(ctx, ci, cand);
      tm.matching_ms = detail::ms_since(t0);
      CandidateRecord* crec = nullptr;
      if (srec) {
        srec->candidates.push_back({cand.object, db_.object_name(cand.object), cand.vote_share, cm.candidate_surfaces,
                                    cm.matches.size(), std::max<std::size_t>(3, params_.matching.min_matches), 0, 0});
        crec = &srec->candidates.back();
      }
      const std::size_t first_of_candidate = out.size();
      if (!passes_match_number(cm.matches, params_.matching)) {
        ppf_fallback(ctx, ci, cand, cm, first_of_candidate, tm, crec, out);
        continue;
      }
      t0 = Clock::now();
      const std::vector<CorrespondenceGroup> groups =
          stages_.grouping(cm.matches, cm.Q, cm.M, stage_context(ctx, cand.object, ci));
      tm.grouping_ms = detail::ms_since(t0);
      if (crec) crec->groups = groups.size();
      for (const CorrespondenceGroup& g : groups)
        for (std::size_t k : g.members)
          detail::require(k < cm.matches.size(), "Recognizer: the grouping stage gave pair ", k, " of ",
                          cm.matches.size());
      for (std::size_t gi = 0; gi < groups.size(); ++gi)
        group_hypothesis(ctx, ci, gi, cand, cm, groups[gi].members, tm, crec, out);
      ppf_fallback(ctx, ci, cand, cm, first_of_candidate, tm, crec, out);
      report(s, "fine", out.size());
    }
    return out;
  }

  // a pose of `object` that is a duplicate (nms) of a refined hypothesis already in `out`
  bool duplicate_of(std::size_t object, const Eigen::Matrix4f& T_scene_model, const std::vector<Detection>& out) const {
    Detection pose;  // is_duplicate compares like with like: object and pose are all it reads
    pose.object = object;
    pose.T_scene_model = T_scene_model;
    return std::any_of(out.begin(), out.end(), [&](const Detection& f) { return is_duplicate(pose, f, params_.nms); });
  }

  // The ICP pose of `d` repeats that of a hypothesis in `out` with the same evidence for its turn (both from
  // descriptor correspondences, or both from point pair features): the same pose (nms); for a model with an axis of
  // near symmetry, the same pose or the same axis (point and direction within nms) where the earlier one was valid
  // and clear of free space, so that it tried the turns about that axis (try_turns) and its turn stood.
  bool refined_duplicate(const Detection& d, const std::vector<Detection>& out, const DepthImage* depth) const {
    const RevolutionAxis& axis = axes_[d.object];
    auto axis_of = [&](const Eigen::Matrix4f& T) {
      return std::make_pair(Eigen::Vector3f(T.topLeftCorner<3, 3>() * axis.point + T.topRightCorner<3, 1>()),
                            Eigen::Vector3f(T.topLeftCorner<3, 3>() * axis.direction));
    };
    const std::pair<Eigen::Vector3f, Eigen::Vector3f> pv =
        axis_of(d.T_refined);  // C++17 lambdas cannot capture bindings
    const Eigen::Vector3f p = pv.first, v = pv.second;
    Detection pose, earlier;  // is_duplicate compares like with like: object and pose are all it reads
    pose.object = d.object;
    pose.T_scene_model = d.T_refined;
    return std::any_of(out.begin(), out.end(), [&](const Detection& f) {
      if (f.object != d.object || (f.stats.ppf_votes > 0) != (d.stats.ppf_votes > 0)) return false;
      earlier.object = f.object;
      earlier.T_scene_model = f.T_refined;
      const bool same_pose = is_duplicate(pose, earlier, params_.nms);
      if (!axis.found) return same_pose;  // its final pose: kept would drop d
      if (!same_pose) {
        const auto [q, w] = axis_of(f.T_refined);
        const float c = std::clamp(v.dot(w) / (v.norm() * w.norm()), -1.0f, 1.0f);
        if (!(double((p - q).norm()) < params_.nms.max_translation && double(std::acos(c)) < params_.nms.max_rotation))
          return false;
      }
      return valid(f) && free_space_violation(f, depth) <= params_.max_free_space_violation;
    });
  }

  // a hypothesis whose ICP pose repeats an earlier one's, recorded (refine_and_verify returned false)
  static void drop_refined_duplicate(const Detection& d, HypothesisRecord h, std::vector<HypothesisRecord>* hrec) {
    if (!hrec) return;
    h.T_scene_model = d.T_scene_model;
    close_record(h, Stage::duplicate, "ICP's pose is that of an earlier hypothesis of the segment (not verified)");
    hrec->push_back(std::move(h));
  }

  // A verified hypothesis joins the segment's unless it repeats one: groups come largest first, so a smaller
  // group that lands on a pose already found is the same instance with less evidence (its score differs by
  // noise only), and the larger one stands.
  void keep_hypothesis(Detection d, HypothesisRecord h, std::vector<Detection>& out,
                       std::vector<HypothesisRecord>* hrec) const {
    if (hrec) {
      h.score = d.score, h.model_inlier_ratio = d.stats.model_inlier_ratio;
      h.scene_inlier_ratio = d.stats.scene_inlier_ratio, h.T_scene_model = d.T_scene_model;
    }
    if (duplicate_of(d.object, d.T_scene_model, out)) {
      if (hrec) {
        close_record(h, Stage::duplicate, "the pose of an earlier hypothesis of the segment");
        hrec->push_back(std::move(h));
      }
      return;
    }
    if (hrec) {
      d.hypothesis = hrec->size();
      hrec->push_back(std::move(h));
    }
    out.push_back(std::move(d));
  }

  // every segment's points in one cloud (empty with fewer than two segments: the segment is the scene)
  static IndexedCloud<PointIndex> scene_cloud(const std::vector<SceneSegment>& segments) {
    Eigen::Index n = 0;
    std::size_t used = 0;
    for (const auto& sg : segments) n += sg.points.cols(), used += sg.points.cols() > 0;
    if (used < 2) return {};
    Eigen::Matrix3Xf P(3, n), N(3, n);
    n = 0;
    for (const auto& sg : segments) {
      P.middleCols(n, sg.points.cols()) = sg.points;
      N.middleCols(n, sg.points.cols()) = sg.normals;
      n += sg.points.cols();
    }
    return IndexedCloud<PointIndex>(std::move(P), std::move(N));
  }

  // the segment's and the model's colours into the turn evidence, when both have them
  void with_colours(TurnEvidence& evidence, const Eigen::Matrix3Xf& segment_colours, std::size_t object) const {
    const Eigen::Matrix3Xf& mc = model_colours(object);
    if (segment_colours.cols() == 0 || mc.cols() == 0) return;
    evidence.scene_colours = &segment_colours;
    evidence.model_colours = &mc;
  }

  // the built-in free-space check, recorded in the statistics; true without a depth image
  bool free_space_ok(Detection& d, const DepthImage* depth) const {
    d.stats.free_space_violation = free_space_violation(d, depth);
    return d.stats.free_space_violation <= params_.max_free_space_violation;
  }
  // the share of d's tested model points the depth image sees through (0 without one, or without model normals)
  double free_space_violation(const Detection& d, const DepthImage* depth) const {
    return FreeSpaceValidator<PointIndex>::violation(d, models_[d.object], depth, params_.free_space);
  }
  // the built-in support-plane check, recorded in the statistics; true without a plane
  bool plane_ok(Detection& d, const Eigen::Vector4f* plane) const {
    return !SupportPlaneValidator<PointIndex>::measure(d, models_[d.object].points(), plane, params_.plane_tolerance) ||
           d.stats.below_plane <= params_.max_below_plane;
  }
  // the built-in colour check, recorded in the statistics; true without colours or where the print says nothing
  bool colour_ok(Detection& d, const std::vector<SceneSegment>& segments) const {
    return !ColourValidator<PointIndex>::measure(d, models_[d.object], model_colours(d.object), segments,
                                                 params_.verification.inlier_distance, params_.revolution.max_points) ||
           !(d.stats.colour_correlation < params_.colour_veto);  // NaN passes
  }

  double min_score_of(const Detection& d) const {
    return d.stats.ppf_votes > 0 ? std::max(params_.min_score, params_.ppf_min_score) : params_.min_score;
  }
  bool valid(const Detection& d) const {
    return d.score >= min_score_of(d) && d.stats.model_inlier_ratio >= params_.min_model_inlier_ratio;
  }

  // ICP of the segment's points onto the model, then the verifier; fills pose, score and statistics. False, with
  // only ICP run, where the ICP pose is a duplicate of an earlier hypothesis' (skip_duplicate_groups).
  bool refine_and_verify(Detection& d, const Eigen::Matrix3Xf& points, const IndexedCloud<PointIndex>& cloud,
                         std::size_t threads, StageTimings& tm, const TurnEvidence& evidence,
                         const IndexedCloud<PointIndex>* scene, const std::vector<Detection>* earlier = nullptr) const {
    const IndexedCloud<PointIndex>& model = models_[d.object];
    StageContext sc;
    sc.segment = d.segments.empty() ? 0 : d.segments.front(), sc.object = d.object, sc.threads = threads;
    sc.axis = &axes_[d.object];
    auto t0 = Clock::now();
    const IcpResult ir = stages_.refinement(points, model, inverse_pose(d.T_scene_model), &d.anchors, sc);
    tm.icp_ms = detail::ms_since(t0);
    detail::require(!ir.converged || ir.T_target_source.allFinite(), "Recognizer: the refinement gave a NaN pose");
    record(d, ir);
    if (ir.converged) d.T_scene_model = inverse_pose(ir.T_target_source);
    d.T_refined = d.T_scene_model;
    if (earlier && params_.skip_duplicate_groups && refined_duplicate(d, *earlier, evidence.depth)) return false;
    t0 = Clock::now();
    const VerificationResult v = stages_.verifier(model, cloud, d.T_scene_model, sc);
    detail::require(
        std::isfinite(v.score) && std::isfinite(v.model_inlier_ratio) && std::isfinite(v.scene_inlier_ratio),
        "Recognizer: the verifier gave a NaN score or inlier ratio");
    record(d, v);
    scene_model_inliers(d, scene);
    tm.verification_ms = detail::ms_since(t0);
    if (valid(d)) try_turns(d, points, cloud, threads, tm, evidence, scene);
    return true;
  }

  // An object cut in two by occlusion or split by the segmentation spans several segments: the model points
  // that the whole scene (every segment) explains count, not only those of the hypothesis' segment.
  void scene_model_inliers(Detection& d, const IndexedCloud<PointIndex>* scene) const {
    if (!scene || scene->size() == 0) return;
    d.stats.model_inlier_ratio =
        std::max(d.stats.model_inlier_ratio,
                 detail::model_inlier_ratio(models_[d.object], *scene, d.T_scene_model, params_.verification));
  }

  static void record(Detection& d, const IcpResult& ir) {
    d.stats.icp_converged = ir.converged;
    d.stats.icp_iterations = ir.iterations;
    d.stats.icp_rmse = ir.rmse;
    d.stats.icp_inlier_ratio = ir.inlier_ratio;
  }
  static void record(Detection& d, const VerificationResult& v) {
    d.stats.histogram_intersection = v.histogram_intersection;
    d.stats.scene_inlier_ratio = v.scene_inlier_ratio;
    d.stats.model_inlier_ratio = v.model_inlier_ratio;
    d.score = v.score;
  }

  // A near surface of revolution: every turn about the model's axis (RecognizerParams::revolution); ICP from
  // the winning turn runs without the anchors, which hold the turn that lost.
  template <class SegmentIndex>
  void try_turns(Detection& d, const Eigen::Matrix3Xf& points, const IndexedCloud<SegmentIndex>& cloud,
                 std::size_t threads, StageTimings& tm, const TurnEvidence& evidence,
                 const IndexedCloud<PointIndex>* scene) const {
    if (!axes_[d.object].found) return;  // also when revolution.turns == 0: no axis was looked for
    const auto t0 = Clock::now();
    IcpParams ip = params_.icp;
    ip.num_threads = threads;
    const TurnResult r = c2f::resolve_turn(models_[d.object], axes_[d.object], points, cloud, d.T_scene_model,
                                           params_.revolution, params_.verification, ip, evidence);
    tm.verification_ms += detail::ms_since(t0);  // mostly the verifier, once per turn
    if (!r.changed) return;
    Detection t = d;
    t.T_scene_model = r.T_scene_model;
    record(t, r.icp);
    record(t, r.verification);
    scene_model_inliers(t, scene);
    t.stats.turn = (d.stats.turn + r.turn) % params_.revolution.turns;  // a merge turns an already turned pose
    t.anchors = IcpAnchors{};                                           // they pinned the turn that lost
    if (valid(t)) d = std::move(t);                                     // a turn never makes a valid detection invalid
  }

  // Scene consistency: one instance seen in two segments. The pose is re-estimated on both segments'
  // points from the stronger pose; the merged result replaces the stronger one when it scores at least as well.
  Detection merge_detections(const Detection& kept, const Detection& weaker, const std::vector<SceneSegment>& segments,
                             std::size_t threads, const DepthImage* depth,
                             const IndexedCloud<PointIndex>* scene) const {
    std::vector<std::size_t> segs = kept.segments;
    for (std::size_t s : weaker.segments)
      if (std::find(segs.begin(), segs.end(), s) == segs.end()) segs.push_back(s);
    if (segs.size() == kept.segments.size()) return kept;  // same segment: a duplicate, nothing to merge
    Eigen::Index n = 0;
    bool coloured = true;
    for (std::size_t s : segs) {
      n += segments[s].points.cols();
      coloured = coloured && segments[s].colours.cols() == segments[s].points.cols();
    }
    Eigen::Matrix3Xf P(3, n), N(3, n), C(3, coloured ? n : 0);
    n = 0;
    for (std::size_t s : segs) {
      P.middleCols(n, segments[s].points.cols()) = segments[s].points;
      N.middleCols(n, segments[s].points.cols()) = segments[s].normals;
      if (coloured) C.middleCols(n, segments[s].points.cols()) = segments[s].colours;
      n += segments[s].points.cols();
    }
    const IndexedCloud<PointIndex> cloud(P, N);
    Detection m = kept;
    m.segments = segs;
    StageTimings tm = kept.timings;
    TurnEvidence evidence;  // no correspondences here: the turn stays when plausible (the print may re-decide it)
    evidence.depth = depth;
    evidence.free_space = params_.free_space;
    with_colours(evidence, C, m.object);
    refine_and_verify(m, P, cloud, threads, tm, evidence, scene);
    m.timings = tm;
    m.stats.colour_correlation = std::numeric_limits<double>::quiet_NaN();
    const bool print_ok = colour_ok(m, segments);  // the merged pose's own print agreement, and the veto
    return m.score >= kept.score && print_ok ? m : kept;
  }

  struct ExtraType {
    FeatureDatabase<DbIndex> db;
    MatchParams matching;
  };
  FeatureDatabase<DbIndex> db_;
  std::vector<ExtraType> extra_;
  Params params_;
  std::vector<IndexedCloud<PointIndex>> models_;
  std::vector<RevolutionAxis> axes_;             // by object; found == false where none (or revolution is off)
  std::vector<PpfModel> ppf_;                    // by object where ppf_candidates > 0 (empty models: no normals)
  std::vector<Eigen::Matrix3Xf> model_colours_;  // by object (or shorter); empty where none
  Stages stages_;
};

}  // namespace c2f
