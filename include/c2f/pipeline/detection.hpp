#pragma once
/// @file
/// What the Recognizer takes and gives: a scene segment (dense surface, keypoints, descriptors of each type) in,
/// a detection (object, pose, score, what each stage saw) out.

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "c2f/core/types.hpp"
#include "c2f/registration/icp.hpp"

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

}  // namespace c2f
