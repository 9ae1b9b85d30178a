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
#include <sstream>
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
#include "c2f/pipeline/explanation.hpp"
#include "c2f/pipeline/model_structures.hpp"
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

/// Keypoints and descriptors of one more descriptor type in a segment (the generalized feature vector:
/// e.g. SIFT on the colour image, back-projected to 3D, beside SHOT).
struct SegmentFeatures {
  Eigen::Matrix3Xf keypoints;    ///< 3 x K keypoints [m], scene frame
  DescriptorMatrix descriptors;  ///< K x D descriptors of that type
};

/// One scene segment: its dense surface (for ICP and verification) and its sparse model M^s.
struct SceneSegment {
  Eigen::Matrix3Xf points;       ///< 3 x N surface points [m], scene (camera) frame
  Eigen::Matrix3Xf normals;      ///< 3 x N unit normals of those points
  Eigen::Matrix3Xf keypoints;    ///< 3 x K keypoints [m], scene frame
  DescriptorMatrix descriptors;  ///< K x D descriptors, row i describes keypoints.col(i)
  /// Features of the extra descriptor types, in the order of Recognizer::add_descriptor_type (fewer
  /// entries than types, or empty ones: that type found nothing in this segment).
  std::vector<SegmentFeatures> extra;
  /// Optional: 3 x N RGB in [0, 1] of the surface points. With the models' colours
  /// (Recognizer::set_model_colours) the print picks among the turns of a near surface of revolution.
  Eigen::Matrix3Xf colours;
};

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

/// What each stage saw for one detection.
struct DetectionStats {
  std::size_t candidate_surfaces = 0;   ///< LNBNN candidate surfaces of this object in the segment
  double vote_share = 0.0;              ///< the object's share of the segment's votes (summed over descriptor types)
  std::size_t matches = 0;              ///< descriptor correspondences after the threshold (all types)
  std::size_t extra_matches = 0;        ///< of those, from the extra descriptor types
  std::size_t group_size = 0;           ///< correspondences of the geometric-consistency group
  std::size_t ransac_iterations = 0;    ///< hypotheses RANSAC drew
  std::size_t ransac_inliers = 0;       ///< RANSAC inliers among the group
  double ppf_votes = 0.0;               ///< votes of the point-pair-feature cluster it came from (0: from RANSAC)
  bool icp_converged = false;           ///< ICP reported convergence
  std::size_t icp_iterations = 0;       ///< ICP iterations
  double icp_rmse = 0.0;                ///< ICP RMS distance [m]
  double icp_inlier_ratio = 0.0;        ///< segment points paired by ICP
  double histogram_intersection = 0.0;  ///< S(A, B), Eq. 8
  double scene_inlier_ratio = 0.0;      ///< segment points explained by the posed model
  double model_inlier_ratio = 0.0;      ///< visible model points explained by the segment
  double free_space_violation = 0.0;    ///< tested model points the depth image sees through (0 without one)
  double below_plane = 0.0;             ///< model points below the support plane (0 without one)
  /// Chromaticity correlation of the segment's colours with the posed model's (resolve_turn's colour agreement);
  /// NaN without colours on both sides or where the print hardly varies
  double colour_correlation = std::numeric_limits<double>::quiet_NaN();
  /// The turn about the model's near-symmetry axis that replaced the fine stage's pose, in units of
  /// 360 / RevolutionParams::turns degrees (0: the pose RANSAC and ICP found; see RecognizerParams::revolution)
  std::size_t turn = 0;
};

/// Wall time of each stage for the segment a detection came from [ms].
struct StageTimings {
  double coarse_ms = 0.0;        ///< LNBNN + voting
  double matching_ms = 0.0;      ///< descriptor matching
  double grouping_ms = 0.0;      ///< geometric consistency
  double ransac_ms = 0.0;        ///< Umeyama inside RANSAC
  double icp_ms = 0.0;           ///< ICP
  double verification_ms = 0.0;  ///< verifier
};

/// One recognised object instance.
struct Detection {
  std::size_t object = 0;                                       ///< object id in the database
  std::string name;                                             ///< object name
  Eigen::Matrix4f T_scene_model = Eigen::Matrix4f::Identity();  ///< model frame -> scene (camera) frame
  /// The pose ICP refined, before a turn about the model's axis replaced it (RecognizerParams::revolution; equal
  /// to T_scene_model where none did). Where ICP did not converge, the pose it started from; after a merge of two
  /// segments (scene consistency), the merge's ICP pose.
  Eigen::Matrix4f T_refined = Eigen::Matrix4f::Identity();
  double score = 0.0;                 ///< verification score in [0, 1], comparable across objects
  std::vector<std::size_t> segments;  ///< segments it explains (more than one after a merge)
  DetectionStats stats;
  StageTimings timings;
  IcpAnchors anchors;  ///< the RANSAC inlier keypoint pairs (scene -> model) that anchored ICP (none after a turn)
  /// its entry in RecognitionExplanation::hypotheses when recognize() was given one, else invalid_index
  std::size_t hypothesis = invalid_index;
};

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
  std::size_t num_threads = 0;  ///< threads (0 = all cores); results never depend on it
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
  ///         a value is NaN/inf, or the depth image holds the nearest depths over another window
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
    std::vector<Detection> all = validated(per_segment, segments, depth, support_plane, rec);
    auto box_of = [&](std::size_t object) { return models_[object].box(); };
    std::vector<Detection> before = explain ? all : std::vector<Detection>{};
    all = drop_outsupported(
        std::move(all), box_of, [](const Detection& d) { return d.stats.ransac_inliers; },
        SupportParams{params_.support_margin, params_.support_ratio}, params_.nms, params_.consistency.min_overlap);
    if (explain) end_dropped(before, all, Stage::outsupported, "a competing pose with more RANSAC inliers: ", rec);
    if (explain) before = all;
    all = non_maximum_suppression(std::move(all), params_.nms);
    if (explain) end_dropped(before, all, Stage::nms, "a duplicate of ", rec);
    if (explain) before = all;
    auto merge = [&](const Detection& kept, const Detection& weaker) {
      return merge_detections(kept, weaker, segments, threads, depth, scene.size() > 0 ? &scene : nullptr);
    };
    all = enforce_scene_consistency(std::move(all), box_of, merge, params_.consistency);
    if (explain) end_dropped(before, all, Stage::consistency, "overlaps (or merged into) ", rec);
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
  // the hypotheses of every segment that pass validation (score and model inliers, free space, the support plane,
  // colour); the others end in their records (`rec`: a detection's record)
  template <class Rec>
  std::vector<Detection> validated(std::vector<std::vector<Detection>>& per_segment,
                                   const std::vector<SceneSegment>& segments, const DepthImage* depth,
                                   const Eigen::Vector4f* support_plane, Rec& rec) const {
    std::vector<Detection> all;
    for (auto& v : per_segment)
      for (auto& d : v) {
        if (!valid(d)) {
          end_invalid(rec(d), d);
          continue;
        }
        if (!free_space_ok(d, depth)) {
          rec(d).free_space_violation = d.stats.free_space_violation;
          close_record(rec(d), Stage::free_space, "free-space violations ", d.stats.free_space_violation,
                       " > max_free_space_violation ", params_.max_free_space_violation);
          continue;
        }
        rec(d).free_space_violation = d.stats.free_space_violation;
        if (!plane_ok(d, support_plane)) {
          close_record(rec(d), Stage::support_plane, "model points below the support plane ", d.stats.below_plane,
                       " > max_below_plane ", params_.max_below_plane);
          continue;
        }
        if (!colour_ok(d, segments)) {
          rec(d).colour_correlation = d.stats.colour_correlation;
          close_record(rec(d), Stage::colour, "colour correlation ", d.stats.colour_correlation, " < colour_veto ",
                       params_.colour_veto);
          continue;
        }
        rec(d).colour_correlation = d.stats.colour_correlation;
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
    std::ostringstream os;
    os.precision(3);
    (os << ... << parts);
    h.reason = os.str();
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

  // one candidate object of a segment with its candidate surfaces per descriptor type (0 = primary)
  struct Candidate {
    std::size_t object = 0;
    double vote_share = 0.0;  // summed over the types
    std::size_t rank = 0;     // position among the primary's candidates (past them: after them)
    std::vector<std::vector<std::size_t>> surfaces;
  };

  // The coarse stage over every descriptor type, combined as add_descriptor_type() describes.
  std::vector<Candidate> coarse_candidates(const SceneSegment& seg, std::size_t threads) const {
    const std::size_t types = 1 + extra_.size();
    LnbnnParams lp = params_.lnbnn;
    lp.num_threads = threads;
    std::vector<Candidate> out;
    auto entry = [&](std::size_t object) -> Candidate& {
      for (auto& c : out)
        if (c.object == object) return c;
      out.push_back({object, 0.0, invalid_index, std::vector<std::vector<std::size_t>>(types)});
      return out.back();
    };
    for (std::size_t t = 0; t < types; ++t) {
      const DescriptorMatrix* d = type_descriptors(seg, t);
      if (!d || d->rows() == 0) continue;
      const std::vector<ObjectCandidate> votes = vote(lnbnn(type_db(t), *d, lp), params_.voting);
      for (std::size_t r = 0; r < votes.size(); ++r) {
        Candidate& c = entry(votes[r].object);
        c.vote_share += votes[r].vote_share;
        c.surfaces[t] = votes[r].surfaces;
        if (t == 0) c.rank = r;
      }
    }
    // a type that did not vote for a candidate: its surfaces of the views the other types chose
    for (auto& c : out)
      for (std::size_t t = 0; t < types; ++t) {
        if (!c.surfaces[t].empty()) continue;
        const auto [first, count] = type_db(t).object_surfaces(c.object);
        for (std::size_t u = 0; u < types; ++u)
          for (std::size_t s : c.surfaces[u]) {
            const std::size_t view = type_db(u).surface(s).view;
            for (std::size_t k = first; k < first + count; ++k)
              if (type_db(t).surface(k).view == view &&
                  std::find(c.surfaces[t].begin(), c.surfaces[t].end(), k) == c.surfaces[t].end())
                c.surfaces[t].push_back(k);
          }
      }
    if (types > 1)  // one type: the vote's own order (its rule), exactly as without extra types
      std::stable_sort(out.begin(), out.end(), [](const Candidate& a, const Candidate& b) {
        if (a.vote_share != b.vote_share) return a.vote_share > b.vote_share;
        return a.rank < b.rank;
      });
    return out;
  }

  // a segment's descriptors of type t (0 = primary), or nullptr when it has none of that type
  static const DescriptorMatrix* type_descriptors(const SceneSegment& seg, std::size_t t) {
    if (t == 0) return &seg.descriptors;
    return t - 1 < seg.extra.size() ? &seg.extra[t - 1].descriptors : nullptr;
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

  // one candidate's correspondences of every descriptor type, pooled: pair k is (Q.col(k), M.col(k))
  struct CandidateMatches {
    std::vector<Correspondence> matches;
    Eigen::Matrix3Xf Q, M;  // scene and model keypoints
    std::size_t candidate_surfaces = 0, extra_matches = 0;
  };

  CandidateMatches candidate_matches(const SegmentContext& ctx, const Candidate& cand) const {
    CandidateMatches cm;
    std::vector<Eigen::Vector3f> scene_pts, model_pts;
    for (std::size_t t = 0; t < 1 + extra_.size(); ++t) {
      const DescriptorMatrix* d = type_descriptors(ctx.seg, t);
      if (!d || d->rows() == 0 || cand.surfaces[t].empty()) continue;
      const Eigen::Matrix3Xf& kp = t == 0 ? ctx.seg.keypoints : ctx.seg.extra[t - 1].keypoints;
      MatchParams mp = t == 0 ? params_.matching : extra_[t - 1].matching;
      mp.num_threads = ctx.threads;
      cm.candidate_surfaces += cand.surfaces[t].size();
      for (const Correspondence& c : match_surfaces<MatchIndex>(type_db(t), make_view(*d), cand.surfaces[t], mp)) {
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
    RansacParams rp = params_.ransac;
    rp.num_threads = ctx.threads;
    rp.seed = detail::SplitMix64(params_.ransac.seed, (std::uint64_t(ctx.s) << 32) ^ (ci << 16) ^ gi).next();
    const RansacResult rr = ransac(src, dst, rp);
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
    const std::vector<Candidate> candidates = coarse_candidates(seg, threads);
    base.coarse_ms = detail::ms_since(t0);
    report(s, "coarse", 0);
    for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
      const Candidate& cand = candidates[ci];
      StageTimings tm = base;
      t0 = Clock::now();
      const CandidateMatches cm = candidate_matches(ctx, cand);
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
      const std::vector<CorrespondenceGroup> groups = group_correspondences(cm.matches, cm.Q, cm.M, params_.grouping);
      tm.grouping_ms = detail::ms_since(t0);
      if (crec) crec->groups = groups.size();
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

  // the free-space check, recorded in the statistics; true without a depth image
  bool free_space_ok(Detection& d, const DepthImage* depth) const {
    d.stats.free_space_violation = free_space_violation(d, depth);
    return d.stats.free_space_violation <= params_.max_free_space_violation;
  }
  // the share of d's tested model points the depth image sees through (0 without one, or without model normals)
  double free_space_violation(const Detection& d, const DepthImage* depth) const {
    const IndexedCloud<PointIndex>& model = models_[d.object];
    if (!depth || depth->empty() || !model.has_normals()) return 0.0;
    return free_space_check(model.points(), model.normals(), d.T_scene_model, *depth, params_.free_space)
        .violation_ratio();
  }

  // the support-plane check, recorded in the statistics; true without a plane
  bool plane_ok(Detection& d, const Eigen::Vector4f* plane) const {
    if (!plane || !plane->allFinite() || plane->head<3>().norm() < 1e-6f) return true;
    const Eigen::Vector3f n = plane->head<3>().normalized();
    const float off = (*plane)(3) / plane->head<3>().norm();
    const Eigen::Matrix3Xf& P = models_[d.object].points();
    const Eigen::Index step = std::max<Eigen::Index>(1, P.cols() / 2000);
    const Eigen::Matrix3f R = d.T_scene_model.topLeftCorner<3, 3>();
    const Eigen::Vector3f t = d.T_scene_model.topRightCorner<3, 1>();
    std::size_t below = 0, total = 0;
    for (Eigen::Index i = 0; i < P.cols(); i += step, ++total)
      if (n.dot(R * P.col(i) + t) + off < -params_.plane_tolerance) ++below;
    d.stats.below_plane = total ? double(below) / double(total) : 0.0;
    return d.stats.below_plane <= params_.max_below_plane;
  }

  // the colour check, recorded in the statistics; true without colours or where the print says nothing
  bool colour_ok(Detection& d, const std::vector<SceneSegment>& segments) const {
    const Eigen::Matrix3Xf& mc = model_colours(d.object);
    if (mc.cols() == 0) return true;
    Eigen::Index n = 0;
    for (std::size_t s : d.segments) {
      if (segments[s].colours.cols() == 0) return true;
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
        detail::colour_correlation(models_[d.object], mc, P, C, d.T_scene_model, params_.verification.inlier_distance,
                                   params_.revolution.max_points);
    return !(d.stats.colour_correlation < params_.colour_veto);  // NaN passes
  }

  double min_score_of(const Detection& d) const {
    return d.stats.ppf_votes > 0 ? std::max(params_.min_score, params_.ppf_min_score) : params_.min_score;
  }
  bool valid(const Detection& d) const {
    return d.score >= min_score_of(d) && d.stats.model_inlier_ratio >= params_.min_model_inlier_ratio;
  }

  // ICP of the segment's points onto the model, then the verifier; fills pose, score and statistics. False, with
  // only ICP run, where the ICP pose is a duplicate of an earlier hypothesis' (skip_duplicate_groups).
  template <class SegmentIndex>
  bool refine_and_verify(Detection& d, const Eigen::Matrix3Xf& points, const IndexedCloud<SegmentIndex>& cloud,
                         std::size_t threads, StageTimings& tm, const TurnEvidence& evidence,
                         const IndexedCloud<PointIndex>* scene, const std::vector<Detection>* earlier = nullptr) const {
    const IndexedCloud<PointIndex>& model = models_[d.object];
    auto t0 = Clock::now();
    IcpParams ip = params_.icp;
    ip.num_threads = threads;
    if (!model.has_normals()) ip.method = IcpMethod::point_to_point;
    const bool anchored = params_.icp_anchor_weight > 0.0 && d.anchors.source.cols() > 0;
    IcpResult ir = icp(points, model, inverse_pose(d.T_scene_model), ip, anchored ? &d.anchors : nullptr);
    if (anchored && ir.converged && ip.method == IcpMethod::point_to_plane && !axes_[d.object].found) {
      // The anchors are keypoint pairs, true only to the keypoint spacing. They hold what the surface leaves
      // loose; a model with no axis of near symmetry (find_revolution_axis: not a mug, not a can) leaves the
      // surface nothing to hold, so the surface alone finishes (docs/real_data.md has the figures). A mug or a
      // can keeps its anchors: without them it may slide about its axis onto a wrong turn.
      const IcpResult fine = icp(points, model, ir.T_target_source, ip);
      if (fine.converged) ir = fine;
    }
    tm.icp_ms = detail::ms_since(t0);
    record(d, ir);
    if (ir.converged) d.T_scene_model = inverse_pose(ir.T_target_source);
    d.T_refined = d.T_scene_model;
    if (earlier && params_.skip_duplicate_groups && refined_duplicate(d, *earlier, evidence.depth)) return false;
    t0 = Clock::now();
    record(d, verify_pose(model, cloud, d.T_scene_model, params_.verification));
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
};

}  // namespace c2f
