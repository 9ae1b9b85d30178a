#pragma once
/// @file
/// The model-building (SLAM) stage of Section 2: RGB-D frames of an object -> one model with a
/// surface per view and the camera trajectory.
///   1. per frame: drop invalid and too-far depth; SIFT keypoints back-projected to 3D; a grid of
///      points with normals for ICP;
///   2. frame to frame: SIFT matches (ratio test) -> Umeyama inside RANSAC on the 3-D pairs -> ICP
///      (point-to-plane) on the dense points; also each frame against the one two back, and the last
///      against the first (loop closure);
///   3. global refinement: every pose at once, a pose graph over those edges (pose_graph.hpp);
///   4. optional: the support plane found by RANSAC and cut away with everything below it, the rest
///      cropped to the object; the object frame then stands on the plane (z up, origin at the
///      object's foot); without it, the object frame is the first camera's;
///   5. multi-view refinement: each frame's kept points by ICP onto all the other frames' points;
///   6. one surface per view, in the object frame, thinned.
/// Frames that cannot be registered (too little texture, too little overlap) are left out and
/// reported, with the reason, instead of bending the model.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/pose.hpp"
#include "c2f/core/sampling.hpp"
#include "c2f/core/types.hpp"
#include "c2f/opencv/rgbd.hpp"
#include "c2f/opencv/sift.hpp"
#include "c2f/registration/icp.hpp"
#include "c2f/registration/plane_fit.hpp"
#include "c2f/registration/pose_graph.hpp"
#include "c2f/registration/ransac.hpp"
#include "c2f/search/indexed_cloud.hpp"

namespace c2f::opencv {

/// Parameters of build_model().
struct ModelBuildingParams {
  DepthRange range{0.1f, 2.0f};  ///< depth outside is dropped (too near / too far) [m]
  /// SIFT with half OpenCV's contrast threshold: objects' prints are weaker texture than a room's
  SiftParams sift = [] {
    SiftParams p;
    p.contrast_threshold = 0.02;
    return p;
  }();
  std::size_t max_back = 3;        ///< a frame that does not register onto the last registered one tries this many back
  float ratio = 0.8f;              ///< Lowe's ratio test on SIFT distances, in (0, 1]
  std::size_t min_keypoints = 30;  ///< a frame with fewer SIFT keypoints with depth has too little texture
  std::size_t min_inliers = 15;    ///< a pair with fewer RANSAC inliers has too little overlap
  RansacParams ransac = [] {
    RansacParams p;
    p.inlier_threshold = 0.015f;
    p.max_iterations = 5000;
    return p;
  }();
  int icp_stride = 4;  ///< ICP uses every icp_stride-th pixel in each direction
  /// window of the dense normals (ICP, the surfaces) [pixels]: wide enough to average out the
  /// sensor's depth steps (a Kinect's are ~2 mm at 0.8 m)
  int normal_radius_px = 6;
  float normal_max_distance = 0.03f;  ///< points farther from the centre are left out of a normal [m]
  IcpParams icp = [] {
    IcpParams p;
    p.max_correspondence_distance = 0.02f;
    p.max_iterations = 60;
    p.rmse_epsilon = 0.0;  // run until the steps are small: a slow slide changes the RMS little
    p.trim_ratio = 0.9;    // the 10% worst pairs are mostly surface seen in one frame only (docs/concepts.md)
    return p;
  }();
  double min_icp_inlier_ratio = 0.3;  ///< ICP pairing fewer dense points than this: RANSAC's pose stands
  bool skip_edges = true;             ///< also register each frame with the one two back
  bool loop_closure = true;           ///< also register the last frame with the first
  PoseGraphParams graph;
  std::size_t refine_rounds = 2;  ///< multi-view ICP rounds after the pose graph (0: none)
  float refine_distance = 0.01f;  ///< their pairing distance [m]
  bool remove_plane = true;       ///< cut the support plane and what lies below it
  float plane_threshold = 0.01f;  ///< points this close to the plane belong to it [m]
  /// With the plane removed: keep points within this horizontal distance of the object's axis (the
  /// centroid, over all frames, of the points above the plane within crop_radius of the first
  /// frame's image centre ray); 0 keeps everything above the plane [m]
  float crop_radius = 0.25f;
  float crop_height = 0.5f;        ///< ... and at most this high above the plane [m] (0: no limit)
  int surface_stride = 2;          ///< pixels between the points of a view's surface
  float surface_spacing = 0.002f;  ///< a view's surface thinned to this spacing [m] (0: not thinned)
  std::size_t num_threads = 0;
};

/// What happened to one input frame.
struct FrameReport {
  std::size_t frame = 0;          ///< index in the input
  std::string name;               ///< the frame's name
  std::size_t valid_points = 0;   ///< pixels with depth in range
  std::size_t keypoints = 0;      ///< SIFT keypoints with depth and a normal
  std::size_t matches = 0;        ///< ratio-test matches with the frame it was registered to
  std::size_t inliers = 0;        ///< RANSAC inliers of those
  double icp_rmse = 0.0;          ///< [m]
  double icp_inlier_ratio = 0.0;  ///< dense points ICP paired
  bool registered = false;        ///< part of the model
  std::string problem;            ///< why not, or a warning ("" when fine)
};

/// One view of the built model, in the object frame.
struct ModelSurface {
  std::size_t frame = 0;                         ///< input frame index
  Eigen::Matrix4f T_model_camera;                ///< camera -> object frame
  PointNormalCloud cloud;                        ///< points and normals [m], object frame
  std::vector<std::array<std::uint8_t, 3>> rgb;  ///< colour per point (empty without a colour image)
};

/// Result of build_model().
struct BuiltModel {
  std::vector<ModelSurface> surfaces;                           ///< registered frames, in input order
  std::vector<FrameReport> frames;                              ///< every input frame
  Eigen::Matrix4f T_model_world = Eigen::Matrix4f::Identity();  ///< world = the first registered camera
  Plane plane;               ///< support plane in the world frame (found == false without)
  bool loop_closed = false;  ///< the last frame registered against the first
  std::size_t edges = 0;     ///< pose-graph edges
  double graph_initial_cost = 0, graph_final_cost = 0;
  std::size_t num_points() const {
    std::size_t n = 0;
    for (const auto& s : surfaces) n += std::size_t(s.cloud.points.cols());
    return n;
  }
};

using BuildProgress = std::function<void(const std::string&)>;

namespace detail {

struct PreparedFrame {
  cv::Mat xyz;
  SiftFeatures sift;
  Eigen::Matrix3Xf grid;  // ICP points (every stride-th pixel with a normal)
  std::unique_ptr<IndexedCloud<KdTreeIndex>> target;
  std::size_t valid = 0;
};

// SIFT matches of a to b: pairs (row of a, row of b) passing the ratio test
inline std::vector<std::pair<std::size_t, std::size_t>> ratio_matches(const DescriptorMatrix& a,
                                                                      const DescriptorMatrix& b, float ratio) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  if (a.rows() == 0 || b.rows() < 2) return out;
  const Eigen::MatrixXf dots = a * b.transpose();  // unit descriptors: |x - y|^2 = 2 - 2 x.y
  for (Eigen::Index i = 0; i < dots.rows(); ++i) {
    Eigen::Index best = 0;
    float d1 = 1e30f, d2 = 1e30f;
    for (Eigen::Index j = 0; j < dots.cols(); ++j) {
      const float d = std::max(0.0f, 2.0f - 2.0f * dots(i, j));
      if (d < d1) {
        d2 = d1, d1 = d, best = j;
      } else if (d < d2) {
        d2 = d;
      }
    }
    if (d1 < ratio * ratio * d2) out.emplace_back(std::size_t(i), std::size_t(best));
  }
  return out;
}

struct PairResult {
  bool ok = false;
  Eigen::Matrix4f T_b_a = Eigen::Matrix4f::Identity();
  std::size_t matches = 0, inliers = 0;
  double icp_rmse = 0, icp_inlier_ratio = 0;
  std::string problem;
};

// registers frame a onto frame b: T_b_a maps a's camera frame into b's
inline PairResult register_pair(const PreparedFrame& a, const PreparedFrame& b, const ModelBuildingParams& p,
                                std::uint64_t seed) {
  PairResult r;
  const auto m = ratio_matches(a.sift.descriptors, b.sift.descriptors, p.ratio);
  r.matches = m.size();
  if (m.size() < p.min_inliers) {
    r.problem = "too little overlap: " + std::to_string(m.size()) + " SIFT matches (need " +
                std::to_string(p.min_inliers) + ")";
    return r;
  }
  Eigen::Matrix3Xf src(3, Eigen::Index(m.size())), dst(3, Eigen::Index(m.size()));
  for (std::size_t k = 0; k < m.size(); ++k) {
    src.col(Eigen::Index(k)) = a.sift.points.col(Eigen::Index(m[k].first));
    dst.col(Eigen::Index(k)) = b.sift.points.col(Eigen::Index(m[k].second));
  }
  RansacParams rp = p.ransac;
  rp.seed = seed;
  rp.num_threads = p.num_threads;
  const RansacResult rr = ransac(src, dst, rp);
  r.inliers = rr.num_inliers;
  if (!rr.converged || rr.num_inliers < p.min_inliers) {
    r.problem = "too little overlap: " + std::to_string(rr.num_inliers) + " RANSAC inliers among " +
                std::to_string(m.size()) + " SIFT matches (need " + std::to_string(p.min_inliers) + ")";
    return r;
  }
  r.ok = true;
  r.T_b_a = rr.T_target_source;
  if (a.grid.cols() > 0 && b.target && b.target->size() > 0) {
    IcpParams ip = p.icp;
    ip.num_threads = p.num_threads;
    const IcpResult ir = icp(a.grid, *b.target, rr.T_target_source, ip);
    r.icp_rmse = ir.rmse;
    r.icp_inlier_ratio = ir.inlier_ratio;
    if (ir.converged && ir.inlier_ratio >= p.min_icp_inlier_ratio)
      r.T_b_a = ir.T_target_source;
    else
      r.problem = "ICP did not settle (" + std::to_string(int(100 * ir.inlier_ratio)) +
                  "% of points paired): RANSAC's pose kept";
  }
  return r;
}

inline PreparedFrame prepare(const RgbdFrame& f, const ModelBuildingParams& p) {
  PreparedFrame out;
  out.xyz = frame_points(f, p.range);
  for (int v = 0; v < out.xyz.rows; ++v)
    for (int u = 0; u < out.xyz.cols; ++u) out.valid += valid_point(out.xyz.at<cv::Vec3f>(v, u));
  if (!f.color.empty()) out.sift = sift_features(f.color, out.xyz, p.sift);
  std::vector<Eigen::Vector3f> pts, nrm;
  for (int v = 0; v < out.xyz.rows; v += p.icp_stride)
    for (int u = 0; u < out.xyz.cols; u += p.icp_stride) {
      const Eigen::Vector3f n = organized_normal(out.xyz, u, v, p.normal_radius_px, p.normal_max_distance);
      if (!n.allFinite()) continue;
      const cv::Vec3f& q = out.xyz.at<cv::Vec3f>(v, u);
      pts.emplace_back(q[0], q[1], q[2]);
      nrm.push_back(n);
    }
  out.grid.resize(3, Eigen::Index(pts.size()));
  Eigen::Matrix3Xf normals(3, Eigen::Index(pts.size()));
  for (std::size_t k = 0; k < pts.size(); ++k) {
    out.grid.col(Eigen::Index(k)) = pts[k];
    normals.col(Eigen::Index(k)) = nrm[k];
  }
  if (!pts.empty()) out.target = std::make_unique<IndexedCloud<KdTreeIndex>>(out.grid, normals);
  return out;
}

inline void check_build_inputs(const std::vector<RgbdFrame>& frames, const ModelBuildingParams& p) {
  const char* fn = "build_model: ";
  ::c2f::detail::require(!frames.empty(), fn, "no frames");
  ::c2f::detail::require(p.ratio > 0 && p.ratio <= 1, fn, "ratio must be in (0, 1]");
  ::c2f::detail::require(p.icp_stride > 0 && p.surface_stride > 0, fn, "strides must be > 0");
  ::c2f::detail::require(p.min_inliers >= 3, fn, "min_inliers must be >= 3");
  ::c2f::detail::require(p.max_back >= 1, fn, "max_back must be >= 1");
  ::c2f::detail::require(p.range.min_depth >= 0 && p.range.min_depth < p.range.max_depth, fn,
                         "the depth range must have 0 <= min_depth < max_depth");
  ::c2f::detail::require(p.normal_radius_px > 0 && p.normal_max_distance > 0 && p.refine_distance > 0 &&
                             p.plane_threshold > 0 && p.surface_spacing >= 0 && p.crop_radius >= 0,
                         fn, "normal window, refine_distance and plane_threshold must be > 0, spacings and crops >= 0");
  for (const auto& f : frames)
    ::c2f::detail::require(!f.color.empty(), fn, "frame '", f.name, "' has no colour image (SIFT needs one)");
}

using Say = std::function<void(const std::string&)>;

// step 1: every frame prepared, and its report (too little texture) started
inline std::vector<PreparedFrame> prepare_frames(const std::vector<RgbdFrame>& frames, const ModelBuildingParams& p,
                                                 BuiltModel& model) {
  std::vector<PreparedFrame> prep(frames.size());
  model.frames.resize(frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    prep[i] = prepare(frames[i], p);
    FrameReport& r = model.frames[i];
    r.frame = i;
    r.name = frames[i].name;
    r.valid_points = prep[i].valid;
    r.keypoints = prep[i].sift.size();
    if (r.keypoints < p.min_keypoints)
      r.problem = "too little texture: " + std::to_string(r.keypoints) + " SIFT keypoints with depth (need " +
                  std::to_string(p.min_keypoints) + ")";
  }
  return prep;
}

// the registered frames and the pose graph over them
struct Chain {
  std::vector<std::size_t> kept;     // input indices of the registered frames
  std::vector<Eigen::Matrix4d> T_w;  // their chained T_world_camera
  std::vector<PoseGraphEdge> edges;
};

// step 2: each usable frame registered onto the last registered one; failing that, onto the ones before it
inline Chain register_chain(const std::vector<PreparedFrame>& prep, const ModelBuildingParams& p, BuiltModel& model,
                            const Say& say) {
  Chain c;
  for (std::size_t i = 0; i < prep.size(); ++i) {
    FrameReport& r = model.frames[i];
    if (!r.problem.empty()) {
      say("frame " + std::to_string(i) + " '" + r.name + "' left out: " + r.problem);
      continue;
    }
    if (c.kept.empty()) {
      c.kept.push_back(i);
      c.T_w.push_back(Eigen::Matrix4d::Identity());
      r.registered = true;
      say("frame " + std::to_string(i) + " '" + r.name + "': " + std::to_string(r.keypoints) +
          " keypoints, the world frame");
      continue;
    }
    PairResult pr;
    std::size_t back = 1, prev = c.kept.back();
    for (; back <= std::min(p.max_back, c.kept.size()); ++back) {
      const std::size_t cand = c.kept[c.kept.size() - back];
      PairResult t = register_pair(prep[i], prep[cand], p, p.ransac.seed ^ (i << 8) ^ cand);
      if (back == 1 || t.ok) pr = std::move(t), prev = cand;
      if (pr.ok) break;
    }
    r.matches = pr.matches;
    r.inliers = pr.inliers;
    r.icp_rmse = pr.icp_rmse;
    r.icp_inlier_ratio = pr.icp_inlier_ratio;
    if (!pr.ok) {
      r.problem = pr.problem + " with frame " + std::to_string(prev);
      say("frame " + std::to_string(i) + " '" + r.name + "' left out: " + r.problem);
      continue;
    }
    const std::size_t node = std::size_t(std::find(c.kept.begin(), c.kept.end(), prev) - c.kept.begin());
    r.problem = pr.problem;
    r.registered = true;
    c.edges.push_back({node, c.kept.size(), pr.T_b_a.cast<double>(), 1.0});
    c.T_w.push_back(c.T_w[node] * pr.T_b_a.cast<double>());
    c.kept.push_back(i);
    say("frame " + std::to_string(i) + " '" + r.name + "': " + std::to_string(pr.inliers) + "/" +
        std::to_string(pr.matches) + " inliers with frame " + std::to_string(prev) + ", ICP " +
        std::to_string(int(100 * pr.icp_inlier_ratio)) + "% paired" + (pr.problem.empty() ? "" : "; " + pr.problem));
  }
  return c;
}

// step 2, extra edges: two back, and the loop; each only where it agrees with the chain roughly (a wrong loop
// closure would bend every pose)
inline void add_extra_edges(const std::vector<PreparedFrame>& prep, const ModelBuildingParams& p, Chain& c,
                            BuiltModel& model, const Say& say) {
  const std::vector<std::size_t>& kept = c.kept;
  auto add_edge = [&](std::size_t a, std::size_t b, bool loop) {  // node a registered onto node b
    const PairResult pr =
        register_pair(prep[kept[a]], prep[kept[b]], p, p.ransac.seed ^ (kept[a] << 8) ^ (kept[b] << 20));
    if (!pr.ok) return false;
    const Eigen::Matrix4f chain = (::c2f::detail::inverse_rigid(c.T_w[b]) * c.T_w[a]).cast<float>();
    const PoseError e = pose_error(pr.T_b_a, chain);
    const double tol_t = loop ? 0.10 + 0.01 * double(kept.size()) : 0.05, tol_r = loop ? 20.0 : 10.0;
    if (e.translation > tol_t || e.rotation * 180.0 / 3.14159265358979323846 > tol_r) return false;
    c.edges.push_back({b, a, pr.T_b_a.cast<double>(), 1.0});
    return true;
  };
  if (p.skip_edges)
    for (std::size_t k = 2; k < kept.size(); ++k) add_edge(k, k - 2, false);
  if (p.loop_closure && kept.size() >= 3) {
    model.loop_closed = add_edge(kept.size() - 1, 0, true);
    say(model.loop_closed ? "loop closed: the last frame registered onto the first"
                          : "no loop closure: the last frame does not register onto the first");
  }
}

// one registered frame's points, normals and colours in the world frame
struct WorldSurface {
  Eigen::Matrix3Xf pts, nrm;
  std::vector<std::array<std::uint8_t, 3>> rgb;
};

// every registered frame's surface (every surface_stride-th pixel with a normal) in the world frame
inline std::vector<WorldSurface> world_surfaces(const std::vector<RgbdFrame>& frames,
                                                const std::vector<PreparedFrame>& prep,
                                                const std::vector<std::size_t>& kept,
                                                const std::vector<Eigen::Matrix4d>& poses,
                                                const ModelBuildingParams& p) {
  std::vector<WorldSurface> raw(kept.size());
  for (std::size_t k = 0; k < kept.size(); ++k) {
    const cv::Mat& xyz = prep[kept[k]].xyz;
    const cv::Mat& color = frames[kept[k]].color;
    std::vector<Eigen::Vector3f> pts, nrm;
    for (int v = 0; v < xyz.rows; v += p.surface_stride)
      for (int u = 0; u < xyz.cols; u += p.surface_stride) {
        const Eigen::Vector3f n = organized_normal(xyz, u, v, p.normal_radius_px, p.normal_max_distance);
        if (!n.allFinite()) continue;
        const cv::Vec3f& q = xyz.at<cv::Vec3f>(v, u);
        pts.emplace_back(q[0], q[1], q[2]);
        nrm.push_back(n);
        const cv::Vec3b c = color.at<cv::Vec3b>(v, u);
        raw[k].rgb.push_back({c[2], c[1], c[0]});
      }
    const Eigen::Matrix4f T = poses[k].cast<float>();
    raw[k].pts.resize(3, Eigen::Index(pts.size()));
    raw[k].nrm.resize(3, Eigen::Index(pts.size()));
    for (std::size_t j = 0; j < pts.size(); ++j) {
      raw[k].pts.col(Eigen::Index(j)) = T.topLeftCorner<3, 3>() * pts[j] + T.topRightCorner<3, 1>();
      raw[k].nrm.col(Eigen::Index(j)) = T.topLeftCorner<3, 3>() * nrm[j];
    }
  }
  return raw;
}

// which points of each surface are the object (keep) and the object with the table around it (near: what the
// multi-view refinement registers, the table pins what two faces of a box leave free)
struct ObjectMasks {
  std::vector<std::vector<bool>> keep, near;
};

// step 4's plane: RANSAC over every surface's points, turned so that the first camera (the origin) is above it
inline Plane support_plane(const std::vector<WorldSurface>& raw, const ModelBuildingParams& p) {
  Eigen::Index total = 0;
  for (const auto& r : raw) total += r.pts.cols();
  Eigen::Matrix3Xf all(3, total);
  total = 0;
  for (const auto& r : raw) all.middleCols(total, r.pts.cols()) = r.pts, total += r.pts.cols();
  PlaneFitParams pp;
  pp.inlier_threshold = p.plane_threshold;
  pp.seed = p.ransac.seed;
  Plane plane = fit_plane(all, pp);
  ::c2f::detail::require(plane.found,
                         "build_model: ", "no support plane found (set remove_plane = false for a scene without one)");
  if (plane.d < 0) plane.normal = -plane.normal, plane.d = -plane.d;
  return plane;
}

// the object's foot on the plane: the mean of the points above it near the first camera's central ray
inline Eigen::Vector3f object_foot(const std::vector<WorldSurface>& raw, const Plane& plane,
                                   const ModelBuildingParams& p) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t cnt = 0;
  const Eigen::Vector3f ray = Eigen::Vector3f::UnitZ();  // the first camera's optical axis, world frame
  for (const auto& r : raw)
    for (Eigen::Index j = 0; j < r.pts.cols(); ++j) {
      const Eigen::Vector3f q = r.pts.col(j);
      const float h = plane.distance(q);
      if (h < p.plane_threshold || (p.crop_height > 0 && h > p.crop_height)) continue;
      if (p.crop_radius > 0 && (q - ray * ray.dot(q)).norm() > p.crop_radius) continue;
      sum += q.cast<double>(), ++cnt;
    }
  ::c2f::detail::require(cnt > 0, "build_model: ", "nothing lies above the support plane");
  const Eigen::Vector3f centre = (sum / double(cnt)).cast<float>();
  return centre - plane.normal * plane.distance(centre);
}

// step 4: the support plane cut away and the rest cropped to the object (model.plane, model.T_model_world: z up,
// x the first camera's x axis in the plane, origin at the foot); everything kept without remove_plane
inline ObjectMasks object_frame(const std::vector<WorldSurface>& raw, const ModelBuildingParams& p, BuiltModel& model) {
  ObjectMasks m;
  m.keep.resize(raw.size());
  for (std::size_t k = 0; k < raw.size(); ++k) m.keep[k].assign(std::size_t(raw[k].pts.cols()), true);
  m.near = m.keep;
  if (!p.remove_plane) return m;
  const Plane plane = support_plane(raw, p);
  model.plane = plane;
  const Eigen::Vector3f up = plane.normal;
  const Eigen::Vector3f centre = object_foot(raw, plane, p);
  for (std::size_t k = 0; k < raw.size(); ++k)
    for (Eigen::Index j = 0; j < raw[k].pts.cols(); ++j) {
      const Eigen::Vector3f q = raw[k].pts.col(j);
      const float h = plane.distance(q);
      const Eigen::Vector3f rel = q - centre;
      const float horizontal = (rel - up * up.dot(rel)).norm();
      const bool inside =
          (p.crop_height <= 0 || h <= p.crop_height) && (p.crop_radius <= 0 || horizontal <= p.crop_radius);
      m.keep[k][std::size_t(j)] = inside && h >= p.plane_threshold;
      m.near[k][std::size_t(j)] = inside && h >= -p.plane_threshold;
    }
  Eigen::Vector3f x = Eigen::Vector3f::UnitX() - up * up.x();
  if (x.norm() < 1e-3f) x = Eigen::Vector3f::UnitY() - up * up.y();
  x.normalize();
  Eigen::Matrix3f R_world_model;
  R_world_model << x, up.cross(x), up;
  Eigen::Matrix4f T_world_model = Eigen::Matrix4f::Identity();
  T_world_model.topLeftCorner<3, 3>() = R_world_model;
  T_world_model.topRightCorner<3, 1>() = centre;
  model.T_model_world = inverse_pose(T_world_model);
  return m;
}

// one round of step 5: each frame's points near the object (every second one) by ICP onto all the other frames';
// frame 0 stays where it is. Moves `raw` and `poses`; returns the frames ICP moved.
inline std::size_t refine_round(std::vector<WorldSurface>& raw, const std::vector<std::vector<bool>>& near,
                                std::vector<Eigen::Matrix4d>& poses, const ModelBuildingParams& p) {
  const std::size_t n_frames = raw.size();
  std::vector<PointNormalCloud> sub(n_frames);
  for (std::size_t k = 0; k < n_frames; ++k) {
    std::vector<std::size_t> idx;
    for (std::size_t j = 0; j < near[k].size(); j += 2)
      if (near[k][j]) idx.push_back(j);
    sub[k] = select_points(PointNormalCloud{raw[k].pts, raw[k].nrm}, idx);
  }
  std::vector<Eigen::Matrix4f> delta(n_frames, Eigen::Matrix4f::Identity());
  std::size_t moved = 0;
  for (std::size_t k = 0; k < n_frames; ++k) {
    Eigen::Index n = 0;
    for (std::size_t o = 0; o < n_frames; ++o)
      if (o != k) n += sub[o].points.cols();
    if (sub[k].points.cols() < 50 || n < 50) continue;
    Eigen::Matrix3Xf tp(3, n), tn(3, n);
    n = 0;
    for (std::size_t o = 0; o < n_frames; ++o)
      if (o != k) {
        tp.middleCols(n, sub[o].points.cols()) = sub[o].points;
        tn.middleCols(n, sub[o].points.cols()) = sub[o].normals;
        n += sub[o].points.cols();
      }
    const IndexedCloud<KdTreeIndex> target(tp, tn);
    IcpParams ip = p.icp;
    ip.max_correspondence_distance = p.refine_distance;
    ip.num_threads = p.num_threads;
    const IcpResult ir = icp(sub[k].points, target, Eigen::Matrix4f::Identity(), ip);
    if (ir.converged && ir.inlier_ratio >= p.min_icp_inlier_ratio) delta[k] = ir.T_target_source, ++moved;
  }
  const Eigen::Matrix4f undo0 = inverse_pose(delta[0]);
  for (std::size_t k = 0; k < n_frames; ++k) {
    const Eigen::Matrix4f D = undo0 * delta[k];
    poses[k] = D.cast<double>() * poses[k];
    raw[k].pts = transform_points(D, raw[k].pts);
    raw[k].nrm = transform_normals(D, raw[k].nrm);
  }
  return moved;
}

// step 6: one surface per registered frame, the object's points only, thinned, in the object frame
inline void model_surfaces(const std::vector<WorldSurface>& raw, const std::vector<std::vector<bool>>& keep,
                           const std::vector<std::size_t>& kept, const std::vector<Eigen::Matrix4d>& poses,
                           const ModelBuildingParams& p, BuiltModel& model) {
  for (std::size_t k = 0; k < kept.size(); ++k) {
    ModelSurface s;
    s.frame = kept[k];
    s.T_model_camera = model.T_model_world * poses[k].cast<float>();
    std::vector<std::size_t> idx;
    for (std::size_t j = 0; j < keep[k].size(); ++j)
      if (keep[k][j]) idx.push_back(j);
    PointNormalCloud c{raw[k].pts, raw[k].nrm};
    c = select_points(c, idx);
    std::vector<std::array<std::uint8_t, 3>> rgb;
    for (std::size_t j : idx) rgb.push_back(raw[k].rgb[j]);
    if (p.surface_spacing > 0 && c.points.cols() > 0) {
      const std::vector<std::size_t> thin = uniform_sample(c.points, p.surface_spacing);
      c = select_points(c, thin);
      std::vector<std::array<std::uint8_t, 3>> t;
      for (std::size_t j : thin) t.push_back(rgb[j]);
      rgb = std::move(t);
    }
    s.cloud.points = transform_points(model.T_model_world, c.points);
    s.cloud.normals = transform_normals(model.T_model_world, c.normals);
    s.rgb = std::move(rgb);
    model.surfaces.push_back(std::move(s));
  }
}

}  // namespace detail

/// Builds an object model from RGB-D frames taken around it (see the file comment for the steps).
/// @param progress optional, told about each frame and step
/// @throws c2f::invalid_argument on no frames, a frame without colour or with bad sizes, parameters out of
///         range, or when fewer than one frame can be used
[[nodiscard]] inline BuiltModel build_model(const std::vector<RgbdFrame>& frames, const ModelBuildingParams& p = {},
                                            const BuildProgress& progress = {}) {
  detail::check_build_inputs(frames, p);
  const detail::Say say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  BuiltModel model;
  const std::vector<detail::PreparedFrame> prep = detail::prepare_frames(frames, p, model);
  detail::Chain chain = detail::register_chain(prep, p, model, say);
  ::c2f::detail::require(!chain.kept.empty(), "build_model: ", "no frame is usable (", model.frames.front().problem,
                         ")");
  detail::add_extra_edges(prep, p, chain, model, say);
  model.edges = chain.edges.size();
  const PoseGraphResult g = optimize_pose_graph(chain.T_w, chain.edges, p.graph);
  model.graph_initial_cost = g.initial_cost;
  model.graph_final_cost = g.final_cost;
  say("pose graph: " + std::to_string(chain.kept.size()) + " poses, " + std::to_string(chain.edges.size()) +
      " edges, cost " + std::to_string(g.initial_cost) + " -> " + std::to_string(g.final_cost));
  std::vector<detail::WorldSurface> raw = detail::world_surfaces(frames, prep, chain.kept, g.poses, p);
  const detail::ObjectMasks masks = detail::object_frame(raw, p, model);
  std::vector<Eigen::Matrix4d> poses = g.poses;
  for (std::size_t round = 0; round < p.refine_rounds && chain.kept.size() > 1; ++round) {
    const std::size_t moved = detail::refine_round(raw, masks.near, poses, p);
    say("multi-view refinement " + std::to_string(round + 1) + ": " + std::to_string(moved) + " of " +
        std::to_string(chain.kept.size()) + " frames moved");
  }
  detail::model_surfaces(raw, masks.keep, chain.kept, poses, p, model);
  say("model: " + std::to_string(model.surfaces.size()) + " of " + std::to_string(frames.size()) + " frames, " +
      std::to_string(model.num_points()) + " points");
  return model;
}

}  // namespace c2f::opencv
