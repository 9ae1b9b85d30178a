#pragma once
/// @file
/// Near surfaces of revolution: a model that turned about an axis still lies mostly on itself (a mug's
/// body with its handle, a bottle with a label). Such a model fits a scene almost as well at any turn
/// about that axis, so the fine stage, which takes its rotation from a few keypoint pairs, can land on a
/// wrong turn; only the part that breaks the symmetry (the handle) tells the turns apart, and the
/// recognizer then tries every turn (RecognizerParams::revolution, docs/concepts.md).

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/pose.hpp"
#include "c2f/core/types.hpp"
#include "c2f/registration/icp.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/indexed_cloud.hpp"
#include "c2f/verification/free_space.hpp"
#include "c2f/verification/normal_histogram.hpp"

namespace c2f {

/// Parameters of find_revolution_axis() and of the recognizer's turn search.
struct RevolutionParams {
  /// Turns tested about the axis (one every 360 / turns degrees), >= 2; 0 = off (no axis is looked for).
  std::size_t turns = 24;
  float tolerance = 0.004f;  ///< a turned model point lies on the model when a model point is this close [m]
  /// The model is near a surface of revolution when at every turn at least this share of its points lies on
  /// it, in (0, 1]: a mug's handle is 5-10% of its points; a box at 45 degrees keeps far fewer.
  double min_overlap = 0.8;
  std::size_t max_points = 2000;  ///< model points tested (an even subsample when it has more), > 0
  /// Turns whose fit (resolve_turn) is within this of the best are plausible, >= 0.
  double margin = 0.02;
  /// Weight of the free-space violation ratio in the fit with a depth image, >= 0: a mug's handle turned into
  /// view where the sensor sees the table behind it makes 5% of its visible points violations.
  double free_space_weight = 2.0;
  /// A descriptor correspondence agrees with a turn when the turned model keypoint lies this close to its
  /// scene keypoint [m], > 0 (the closer, the more: see TurnEvidence).
  float keypoint_distance = 0.015f;
  /// Models whose every turn keeps more than this share of points on the model are exact surfaces of
  /// revolution (a can): the geometry cannot tell their turns apart, so the recognizer does not search them.
  double exact_overlap = 0.99;
  /// With colours (TurnEvidence): the print decides among the plausible turns when the best of them
  /// correlates at least this well with the segment's colours, in [-1, 1] (above 1: colours are not used) ...
  double min_colour_correlation = 0.25;
  /// ... and then the turns correlating more than this below the best are dropped, >= 0.
  double colour_margin = 0.1;
};

namespace detail {
/// Throws c2f::invalid_argument unless every field of `p` is in range (turns = 0, off, passes).
inline void check_revolution_params(const RevolutionParams& p, const char* fn) {
  require(p.turns == 0 || p.turns >= 2, fn, "revolution turns must be 0 (off) or >= 2, got ", p.turns);
  require(p.tolerance > 0.0f && p.keypoint_distance > 0.0f, fn,
          "revolution tolerance and keypoint_distance must be > 0");
  require(p.min_overlap > 0.0 && p.min_overlap <= 1.0 && p.exact_overlap > 0.0 && p.exact_overlap <= 1.0, fn,
          "revolution min_overlap and exact_overlap must be in (0, 1]");
  require(p.max_points > 0, fn, "revolution max_points must be > 0");
  require(p.margin >= 0.0 && p.free_space_weight >= 0.0, fn, "revolution margin and free_space_weight must be >= 0");
  require(p.min_colour_correlation >= -1.0 && p.colour_margin >= 0.0, fn,
          "revolution min_colour_correlation must be >= -1 and colour_margin >= 0");
}
}  // namespace detail

/// An axis of near rotational symmetry of a model, in the model frame.
struct RevolutionAxis {
  bool found = false;                                    ///< the model is near a surface of revolution
  Eigen::Vector3f point = Eigen::Vector3f::Zero();       ///< a point on the axis [m]
  Eigen::Vector3f direction = Eigen::Vector3f::UnitZ();  ///< unit direction
  double min_overlap = 0.0;  ///< the lowest share of turned points lying on the model over the turns tested
  /// The model -> model rotation by `angle` [rad] about the axis.
  Eigen::Matrix4f turn(float angle) const { return turn_about(point, direction, angle); }
  static Eigen::Matrix4f turn_about(const Eigen::Vector3f& p, const Eigen::Vector3f& d, float angle) {
    Eigen::Matrix4f T = Eigen::Matrix4f::Identity();
    const Eigen::Matrix3f R = Eigen::AngleAxisf(angle, d.normalized()).toRotationMatrix();
    T.topLeftCorner<3, 3>() = R;
    T.topRightCorner<3, 1>() = p - R * p;
    return T;
  }
};

namespace detail {
/// find_revolution_axis' candidate directions: the principal axes of the points and of the normals (a short, wide
/// cylinder's axis is the normals' major axis, a tall one's their minor axis; a handle can tilt the points' axes
/// when two of their spreads are close), each once (5 degrees apart).
inline std::vector<Eigen::Vector3f> revolution_candidates(const Eigen::Matrix3Xd& centred,
                                                          const Eigen::Matrix3Xd& normals) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(centred * centred.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig_n(normals * normals.transpose());
  std::vector<Eigen::Vector3f> candidates;
  for (const Eigen::Matrix3d& axes : {eig.eigenvectors(), eig_n.eigenvectors()})
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f d = axes.col(k).cast<float>().normalized();
      if (std::none_of(candidates.begin(), candidates.end(),
                       [&](const Eigen::Vector3f& c) { return std::abs(c.dot(d)) > 0.996f; }))
        candidates.push_back(d);
    }
  return candidates;
}

/// An axis (p, d) refined: ICP of the quarter-turned model onto itself leaves the turn (the surface does not
/// constrain it) and corrects the axis' tilt and offset; the axis of the rotation it ends at is the refined axis,
/// taken where ICP converged within 20 degrees of the quarter turn.
template <class Index>
void refine_revolution_axis(const Eigen::Matrix3Xf& pts, const IndexedCloud<Index>& model,
                            const RevolutionParams& params, Eigen::Vector3f& p, Eigen::Vector3f& d) {
  constexpr float two_pi = 6.28318530717958647692f;
  IcpParams ip;
  ip.max_correspondence_distance = std::max(0.01f, 2.0f * params.tolerance);
  ip.max_iterations = 30;
  ip.num_threads = 1;
  const IcpResult r = icp(pts, model, RevolutionAxis::turn_about(p, d, 0.25f * two_pi), ip);
  if (!r.converged) return;
  const Eigen::Matrix3f R = r.T_target_source.topLeftCorner<3, 3>();
  const Eigen::AngleAxisf aa(R);
  if (!(std::abs(aa.angle() - 0.25f * two_pi) < 0.35f)) return;
  Eigen::Vector3f axis = aa.axis().normalized();
  if (axis.dot(d) < 0.0f) axis = -axis;
  // a point c on the axis: (I - R) c = t without its component along the axis, solved in the plane
  // normal to the axis (where I - R is invertible), so c is the axis point nearest the centroid
  const Eigen::Vector3d a = axis.cast<double>();
  const Eigen::Vector3d t = r.T_target_source.topRightCorner<3, 1>().cast<double>();
  Eigen::Matrix<double, 3, 2> P;
  P.col(0) = a.unitOrthogonal();
  P.col(1) = a.cross(P.col(0));
  const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() - R.cast<double>();
  const Eigen::Matrix2d B = P.transpose() * A * P;
  const Eigen::Vector3d c = P * (B.inverse() * (P.transpose() * t)) + a * a.dot(p.cast<double>());
  if (c.allFinite() && axis.allFinite()) {
    d = axis;
    p = c.cast<float>();
  }
}

/// The share of `pts` turned by `angle` about (p, d) that lies within sqrt(tol_sq) of the model.
template <class Index>
double turned_overlap(const IndexedCloud<Index>& model, const Eigen::Matrix3Xf& pts, const Eigen::Vector3f& p,
                      const Eigen::Vector3f& d, float angle, float tol_sq) {
  const Eigen::Matrix3Xf moved = transform_points(RevolutionAxis::turn_about(p, d, angle), pts);
  std::size_t on = 0;
  for (Eigen::Index i = 0; i < moved.cols(); ++i) {
    std::size_t idx = 0;
    float sq = 0.0f;
    on += traits::nearest_within(model.index(), moved.col(i).data(), tol_sq, &idx, &sq) > 0;
  }
  return double(on) / double(moved.cols());
}
}  // namespace detail

/// Looks for an axis about which `model` (with normals) turns onto itself. The candidates are the principal
/// axes of the points and of the normals, through the centroid; each is refined by ICP of the model turned by 90
/// degrees onto itself (the rotation ICP settles on has the true axis, wherever a handle put the centroid), then the
/// model is turned by every multiple of 360 / turns degrees and the share of its points within `tolerance` of the model
/// counted (the ICP refinement is used only where ICP converged within 20 degrees of the quarter turn; the
/// tolerance must exceed the model's point spacing, so sparse keypoint models rarely get an axis). The best
/// candidate is returned; `found` says whether its lowest share reaches min_overlap.
/// @throws c2f::invalid_argument when the model is empty or has no normals, or parameters are out of range
template <class Index>
[[nodiscard]] RevolutionAxis find_revolution_axis(const IndexedCloud<Index>& model,
                                                  const RevolutionParams& params = {}) {
  const char* fn = "find_revolution_axis: ";
  detail::require(model.size() > 0 && model.has_normals(), fn, "the model needs points with normals");
  detail::require(params.turns >= 2, fn, "turns must be >= 2, got ", params.turns);
  detail::check_revolution_params(params, fn);
  const Eigen::Matrix3Xf& all = model.points();
  const Eigen::Index n = all.cols();
  const Eigen::Index stride =
      std::max<Eigen::Index>(1, (n + Eigen::Index(params.max_points) - 1) / Eigen::Index(params.max_points));
  Eigen::Matrix3Xf pts(3, (n + stride - 1) / stride);
  for (Eigen::Index i = 0, k = 0; i < n; i += stride, ++k) pts.col(k) = all.col(i);
  const Eigen::Matrix3Xd all_d = all.cast<double>();
  const Eigen::Vector3d mean = all_d.rowwise().mean();
  const std::vector<Eigen::Vector3f> candidates =
      detail::revolution_candidates(all_d.colwise() - mean, model.normals().template cast<double>());
  const float tol_sq = params.tolerance * params.tolerance;
  constexpr float two_pi = 6.28318530717958647692f;
  RevolutionAxis best;
  best.min_overlap = -1.0;
  for (const Eigen::Vector3f& candidate : candidates) {
    Eigen::Vector3f d = candidate;
    Eigen::Vector3f p = mean.cast<float>();
    detail::refine_revolution_axis(pts, model, params, p, d);
    double lowest = 1.0;
    for (std::size_t k = 1; k < params.turns && lowest > best.min_overlap; ++k)
      lowest =
          std::min(lowest, detail::turned_overlap(model, pts, p, d, two_pi * float(k) / float(params.turns), tol_sq));
    if (lowest > best.min_overlap) {
      best.point = p;
      best.direction = d;
      best.min_overlap = lowest;
    }
  }
  best.found = best.min_overlap >= params.min_overlap;
  return best;
}

/// What resolve_turn() may use beyond the segment; every part is optional.
struct TurnEvidence {
  const DepthImage* depth = nullptr;  ///< the scene's depth image: free-space violations enter the fit
  FreeSpaceParams free_space;         ///< how they are counted
  /// Descriptor correspondences of the candidate object (the recognizer passes all its matches, the hypothesis'
  /// RANSAC inliers among them), pair i is column i of both (scene frame, model frame): among the turns that fit
  /// the surface equally well, the one they agree with best is taken (each pair within
  /// RevolutionParams::keypoint_distance adds 1 - (distance / keypoint_distance)^2).
  const Eigen::Matrix3Xf* scene_keypoints = nullptr;
  const Eigen::Matrix3Xf* model_keypoints = nullptr;
  /// RGB in [0, 1] of every segment point (one column per point of resolve_turn's `points`) and of every model
  /// point: a turn's colour agreement is the correlation of the segment's chromaticities with those of the
  /// model points nearest to them (within the verifier's inlier distance) under that turn, over the three
  /// channels pooled. Shading (the training views and the scene are lit differently) divides out of a
  /// chromaticity; the correlation leaves a global tint unchanged too. Both or neither.
  const Eigen::Matrix3Xf* scene_colours = nullptr;
  const Eigen::Matrix3Xf* model_colours = nullptr;
};

namespace detail {
/// The step of the colour agreement's subsample of n segment points: every step-th, between max_points and twice
/// as many.
inline std::size_t colour_step(Eigen::Index n, std::size_t max_points) {
  return std::size_t(std::max<Eigen::Index>(1, n / Eigen::Index(std::max<std::size_t>(1, max_points))));
}

/// The colour agreement of TurnEvidence from its pairs: `nearest` holds the model point paired with every `step`-th
/// segment point (invalid_index: none within the distance); see colour_correlation.
inline double colour_correlation_of(const std::vector<std::size_t>& nearest, std::size_t step,
                                    const Eigen::Matrix3Xf& model_colours, const Eigen::Matrix3Xf& colours) {
  Eigen::Vector3d ss = Eigen::Vector3d::Zero(), sm = ss, sss = ss, smm = ss, ssm = ss;
  double pairs = 0.0;
  constexpr double min_brightness = 0.15;  // r + g + b
  for (std::size_t j = 0; j < nearest.size(); ++j) {
    if (nearest[j] == invalid_index) continue;
    Eigen::Vector3d a = colours.col(Eigen::Index(j * step)).cast<double>(),
                    b = model_colours.col(Eigen::Index(nearest[j])).cast<double>();
    if (a.sum() < min_brightness || b.sum() < min_brightness) continue;  // too dark for a hue
    a /= a.sum(), b /= b.sum();                                          // chromaticity: shading divides out
    ss += a, sm += b, sss += a.cwiseProduct(a), smm += b.cwiseProduct(b), ssm += a.cwiseProduct(b);
    pairs += 1.0;
  }
  if (pairs < 30.0) return std::numeric_limits<double>::quiet_NaN();
  const double cov = (ssm - ss.cwiseProduct(sm) / pairs).sum();
  const double vs = (sss - ss.cwiseProduct(ss) / pairs).sum(), vm = (smm - sm.cwiseProduct(sm) / pairs).sum();
  constexpr double min_variance = 1e-3;  // per pair, over the channels: a plain or grey print is below
  if (vs < min_variance * pairs || vm < min_variance * pairs) return std::numeric_limits<double>::quiet_NaN();
  return cov / std::sqrt(vs * vm);
}

/// The pairs of the colour agreement of one pose: the model point nearest to every step-th segment point within
/// max_distance (invalid_index where none is).
template <class ModelIndex>
std::vector<std::size_t> colour_pairs(const IndexedCloud<ModelIndex>& model, const Eigen::Matrix3Xf& points,
                                      const Eigen::Matrix4f& T_scene_model, float max_distance, std::size_t step) {
  const Eigen::Matrix4f T = inverse_pose(T_scene_model);
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>();
  const Eigen::Vector3f t = T.topRightCorner<3, 1>();
  std::vector<std::size_t> nearest((std::size_t(points.cols()) + step - 1) / step, invalid_index);
  const float max_sq = max_distance * max_distance;
  for (std::size_t j = 0; j < nearest.size(); ++j) {
    const Eigen::Vector3f q = R * points.col(Eigen::Index(j * step)) + t;
    float sq = 0.0f;
    if (traits::nearest_within(model.index(), q.data(), max_sq, &nearest[j], &sq) == 0) nearest[j] = invalid_index;
  }
  return nearest;
}

/// The colour agreement of TurnEvidence for one pose: the correlation of the chromaticities (r, g, b) / (r + g + b)
/// of the segment points (every colour_step-th) with those of the nearest model points within max_distance, pairs
/// too dark for a hue left out; NaN when fewer than 30 pairs are found or either side's chromaticities hardly vary
/// (a plain or grey surface says nothing).
template <class ModelIndex>
double colour_correlation(const IndexedCloud<ModelIndex>& model, const Eigen::Matrix3Xf& model_colours,
                          const Eigen::Matrix3Xf& points, const Eigen::Matrix3Xf& colours,
                          const Eigen::Matrix4f& T_scene_model, float max_distance, std::size_t max_points) {
  const std::size_t step = colour_step(points.cols(), max_points);
  return colour_correlation_of(colour_pairs(model, points, T_scene_model, max_distance, step), step, model_colours,
                               colours);
}
}  // namespace detail

/// What resolve_turn() chose.
struct TurnResult {
  bool changed = false;  ///< a turn replaced the given pose (the fields below describe it; else they are unset)
  std::size_t turn = 0;  ///< the turn taken, in units of 360 / RevolutionParams::turns degrees
  Eigen::Matrix4f T_scene_model = Eigen::Matrix4f::Identity();  ///< the turned pose, refined by ICP (and the print)
  IcpResult icp;                                                ///< ICP from the turn
  VerificationResult verification;                              ///< the verifier on the refined pose
};

namespace detail {
inline void check_turn_inputs(const RevolutionParams& params, const Eigen::Matrix3Xf& points, std::size_t model_size,
                              const TurnEvidence& evidence) {
  const char* fn = "resolve_turn: ";
  require(params.turns >= 2, fn, "turns must be >= 2, got ", params.turns);
  check_revolution_params(params, fn);
  const bool pairs = evidence.scene_keypoints && evidence.model_keypoints;
  require(!pairs || evidence.scene_keypoints->cols() == evidence.model_keypoints->cols(), fn,
          evidence.scene_keypoints ? evidence.scene_keypoints->cols() : 0, " scene but ",
          evidence.model_keypoints ? evidence.model_keypoints->cols() : 0, " model keypoints");
  const bool colours = evidence.scene_colours && evidence.model_colours;
  require(!colours || (evidence.scene_colours->cols() == points.cols() &&
                       std::size_t(evidence.model_colours->cols()) == model_size),
          fn, "colours for ", evidence.scene_colours ? evidence.scene_colours->cols() : 0, " of ", points.cols(),
          " segment points and ", evidence.model_colours ? evidence.model_colours->cols() : 0, " of ", model_size,
          " model points");
  require(bool(evidence.scene_colours) == bool(evidence.model_colours), fn,
          "colours of the segment and of the model go together");
}

/// The pose turned by k of `turns` steps about the model's axis.
inline Eigen::Matrix4f turned_pose(const Eigen::Matrix4f& T_scene_model, const RevolutionAxis& axis, std::size_t k,
                                   std::size_t turns) {
  return Eigen::Matrix4f(T_scene_model * axis.turn(6.28318530717958647692f * float(k) / float(turns)));
}

/// The fit resolve_turn takes from a pose: the verifier's scene inlier ratio less free_space_weight times the
/// free-space violation ratio with a depth image, else plus the model inlier ratio.
inline double fit_of(double scene_inlier_ratio, double model_inlier_ratio, const Eigen::Matrix4f& T,
                     const Eigen::Matrix3Xf& model_points, const Eigen::Matrix3Xf& model_normals,
                     const RevolutionParams& params, const TurnEvidence& evidence) {
  if (!evidence.depth || evidence.depth->empty()) return scene_inlier_ratio + model_inlier_ratio;
  return scene_inlier_ratio -
         params.free_space_weight *
             free_space_check(model_points, model_normals, T, *evidence.depth, evidence.free_space).violation_ratio();
}

/// The fit of one turn, the same number as turn_fit's without the verifier's histograms (and, with a depth image,
/// without the model side's searches, which the fit does not use). With `nearest`, the scene side's searches also
/// give the pairs of the turn's colour agreement (scene_inlier_ratio; empty when no model point faces the camera).
template <class ModelIndex, class SegmentIndex>
double turn_score(const IndexedCloud<ModelIndex>& model, const IndexedCloud<SegmentIndex>& segment,
                  const Eigen::Matrix4f& T, const VerificationParams& verification, const RevolutionParams& params,
                  const TurnEvidence& evidence, std::vector<std::size_t>* nearest = nullptr, std::size_t step = 1) {
  check_verify_inputs(model.size(), model.has_normals(), segment.size(), segment.has_normals(), T, verification);
  if (nearest) nearest->clear();
  double scene = 0.0, model_side = 0.0;  // the verifier's ratios: both 0 when no model point faces the camera
  if (evidence.depth && !evidence.depth->empty()) {
    if (any_visible(model, T, verification)) scene = scene_inlier_ratio(model, segment, T, verification, nearest, step);
  } else {
    const VisibleModel v = visible_model(model, T, verification);
    if (v.points.cols() > 0) {
      scene = scene_inlier_ratio(model, segment, T, verification, nearest, step);
      model_side = model_inlier_ratio(v, segment, verification);
    }
  }
  return fit_of(scene, model_side, T, model.points(), model.normals(), params, evidence);
}

/// The verifier on a pose and the fit resolve_turn takes from it (verify_pose requires the model's normals).
struct TurnFit {
  VerificationResult v;
  double fit = 0.0;
};
template <class ModelIndex, class SegmentIndex>
TurnFit turn_fit(const IndexedCloud<ModelIndex>& model, const IndexedCloud<SegmentIndex>& segment,
                 const Eigen::Matrix4f& T, const VerificationParams& verification, const RevolutionParams& params,
                 const TurnEvidence& evidence) {
  TurnFit r{verify_pose(model, segment, T, verification)};
  r.fit = fit_of(r.v.scene_inlier_ratio, r.v.model_inlier_ratio, T, model.points(), model.normals(), params, evidence);
  return r;
}

/// How well the correspondences agree with a pose: each pair within keypoint_distance adds 1 - (d / that)^2.
inline double keypoint_agreement(const Eigen::Matrix4f& T, const TurnEvidence& evidence, float keypoint_distance) {
  const Eigen::Matrix3Xf moved = transform_points(T, *evidence.model_keypoints);
  const double tau_sq = double(keypoint_distance) * double(keypoint_distance);
  double a = 0.0;
  for (Eigen::Index i = 0; i < moved.cols(); ++i)
    a += std::max(0.0, 1.0 - double((moved.col(i) - evidence.scene_keypoints->col(i)).squaredNorm()) / tau_sq);
  return a;
}

/// The plausible turn of the best colour agreement where it reaches min_colour_correlation, with `left` reduced to
/// the turns within colour_margin of it; else params.turns (colours do not decide) and `left` as it was.
/// `nearest[k]` holds turn k's pairs of every `step`-th segment point (turn_score; empty: none).
inline std::size_t colour_turn(const std::vector<std::vector<std::size_t>>& nearest, std::size_t step,
                               const RevolutionParams& params, const TurnEvidence& evidence,
                               std::vector<std::size_t>& left) {
  std::size_t by_colour = params.turns;
  std::vector<double> r(params.turns, std::numeric_limits<double>::quiet_NaN());
  for (std::size_t k : left)
    r[k] = colour_correlation_of(nearest[k], step, *evidence.model_colours, *evidence.scene_colours);
  for (std::size_t k : left)
    if (std::isfinite(r[k]) && (by_colour == params.turns || r[k] > r[by_colour])) by_colour = k;
  if (by_colour == params.turns || !(r[by_colour] >= params.min_colour_correlation)) return params.turns;
  const double bar = r[by_colour] - params.colour_margin;
  left.erase(std::remove_if(left.begin(), left.end(), [&](std::size_t k) { return !(r[k] >= bar); }), left.end());
  return by_colour;
}

/// The turn resolve_turn takes among the plausible ones `left` (ascending): with correspondences the one they agree
/// with best (ties: the pose itself, then the better fit); else the pose when it is left, else the colour's turn
/// (by_colour < turns) or the best fit's.
inline std::size_t chosen_turn(const std::vector<std::size_t>& left, const std::vector<double>& fits,
                               std::size_t by_colour, const Eigen::Matrix4f& T_scene_model, const RevolutionAxis& axis,
                               const RevolutionParams& params, const TurnEvidence& evidence) {
  std::size_t chosen = 0;
  if (evidence.scene_keypoints && evidence.model_keypoints) {
    double most = 0.0;
    bool any = false;
    for (std::size_t k : left) {
      const double a =
          keypoint_agreement(turned_pose(T_scene_model, axis, k, params.turns), evidence, params.keypoint_distance);
      if (!any || a > most || (a == most && chosen != 0 && fits[k] > fits[chosen])) most = a, chosen = k;
      any = true;
    }
  } else if (left.empty() || left.front() != 0) {
    chosen =
        by_colour < params.turns ? by_colour : std::size_t(std::max_element(fits.begin(), fits.end()) - fits.begin());
  }
  return chosen;
}

/// ICP leaves the turn loose where the shape cannot hold it: the pose turned to the best colour agreement within one
/// step either way, in sixths of a step.
template <class ModelIndex>
Eigen::Matrix4f print_turn(const IndexedCloud<ModelIndex>& model, const RevolutionAxis& axis,
                           const Eigen::Matrix3Xf& points, const Eigen::Matrix4f& T, const RevolutionParams& params,
                           float inlier_distance, const TurnEvidence& evidence) {
  const float step = 6.28318530717958647692f / float(params.turns);
  double best_r = -2.0;
  Eigen::Matrix4f best = T;
  for (int j = -6; j <= 6; ++j) {
    const Eigen::Matrix4f Tj = T * axis.turn(step * float(j) / 6.0f);
    const double r = colour_correlation(model, *evidence.model_colours, points, *evidence.scene_colours, Tj,
                                        inlier_distance, params.max_points);
    if (std::isfinite(r) && r > best_r) best_r = r, best = Tj;
  }
  return best;
}
}  // namespace detail

/// Tries every turn of a pose about the model's axis of near rotational symmetry (turn 0 is the pose itself).
/// Each turn's fit is the verifier's scene inlier ratio (segment points the posed model explains) and, with
/// evidence.depth, less free_space_weight times its free-space violation ratio (model points where the sensor
/// saw farther: a handle turned into view), or without a depth image plus the model inlier ratio (visible model
/// points the segment explains; it counts model points the model itself hides, such as a handle behind the
/// body, which the depth image does not). The turns whose fit is within params.margin of the best are
/// the plausible ones: where the part that breaks the symmetry (a handle) is hidden, several are. With colours
/// (TurnEvidence), when the best plausible turn's colour agreement reaches params.min_colour_correlation, the
/// plausible turns more than params.colour_margin below it are dropped: the print decides what the shape
/// cannot. Among those left the one the descriptor correspondences agree with best is taken (see
/// TurnEvidence); on a tie the pose itself when it is left, else the better fit; without correspondences the
/// pose stays when it is left, else the turn of the best colour agreement (when colours decided) or of the
/// best fit is taken. The turn taken is refined by ICP of the segment onto the model; when colours decided,
/// ICP's result (which the shape leaves loose about the axis) is then turned to the best colour agreement within
/// one step either way, in sixths of a step, and that happens even when the pose itself was taken. The result
/// replaces the pose when it is still plausible (and ICP converged); otherwise the pose is left as it was, even
/// when it was not plausible. Exact surfaces of revolution (axis.min_overlap > params.exact_overlap: a can) are
/// searched only with colours, and only a colour decision turns them; models without an axis are left as they are.
/// @param model   the model (model frame, with normals) and its axis from find_revolution_axis()
/// @param points  the segment's points (scene frame), the ICP source
/// @param segment the same points indexed, with normals
/// @param T_scene_model the pose to question
/// @throws c2f::invalid_argument as verify_pose() and icp() do, when params are out of range, or the
///         correspondences differ in number
template <class ModelIndex, class SegmentIndex>
[[nodiscard]] TurnResult resolve_turn(const IndexedCloud<ModelIndex>& model, const RevolutionAxis& axis,
                                      const Eigen::Matrix3Xf& points, const IndexedCloud<SegmentIndex>& segment,
                                      const Eigen::Matrix4f& T_scene_model, const RevolutionParams& params = {},
                                      const VerificationParams& verification = {}, IcpParams icp_params = {},
                                      const TurnEvidence& evidence = {}) {
  detail::check_turn_inputs(params, points, model.size(), evidence);
  detail::require(segment.size() == std::size_t(points.cols()), "resolve_turn: the segment has ", segment.size(),
                  " points indexed but ", points.cols(), " points");
  TurnResult out;
  const bool colours = evidence.scene_colours && evidence.model_colours;
  const bool exact = axis.min_overlap > params.exact_overlap;
  if (!axis.found || (exact && (!colours || params.min_colour_correlation > 1.0))) return out;
  std::vector<double> fits(params.turns);
  std::vector<std::vector<std::size_t>> nearest(colours ? params.turns : 0);  // each turn's colour pairs
  const std::size_t step = detail::colour_step(points.cols(), params.max_points);
  for (std::size_t k = 0; k < params.turns; ++k) {
    const Eigen::Matrix4f Tk = detail::turned_pose(T_scene_model, axis, k, params.turns);
    fits[k] =
        detail::turn_score(model, segment, Tk, verification, params, evidence, colours ? &nearest[k] : nullptr, step);
    if (colours && nearest[k].empty())  // no model point faced the camera: the scene side was not searched
      nearest[k] = detail::colour_pairs(model, points, Tk, verification.inlier_distance, step);
  }
  const double best_fit = *std::max_element(fits.begin(), fits.end());
  std::vector<std::size_t> left;  // the plausible turns, ascending (turn 0 first when it is one)
  for (std::size_t k = 0; k < params.turns; ++k)
    if (fits[k] >= best_fit - params.margin) left.push_back(k);
  const std::size_t by_colour =  // the best colour agreement, when colours decide
      colours ? detail::colour_turn(nearest, step, params, evidence, left) : params.turns;
  if (exact && by_colour == params.turns) return out;  // only a print tells an exact surface's turns apart
  const std::size_t chosen = detail::chosen_turn(left, fits, by_colour, T_scene_model, axis, params, evidence);
  const bool by_print = by_colour < params.turns;
  if (chosen == 0 && !by_print) return out;
  const IcpResult ir =
      icp(points, model, inverse_pose(detail::turned_pose(T_scene_model, axis, chosen, params.turns)), icp_params);
  if (!ir.converged) return out;
  Eigen::Matrix4f T = inverse_pose(ir.T_target_source);
  if (by_print) T = detail::print_turn(model, axis, points, T, params, verification.inlier_distance, evidence);
  const detail::TurnFit refined = detail::turn_fit(model, segment, T, verification, params, evidence);
  if (refined.fit < best_fit - params.margin) return out;
  out.changed = true;
  out.turn = chosen;
  out.T_scene_model = T;
  out.icp = ir;
  out.verification = refined.v;
  return out;
}

}  // namespace c2f
