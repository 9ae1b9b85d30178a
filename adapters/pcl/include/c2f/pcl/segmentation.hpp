#pragma once
/// @file
/// Scene segmentation (Section 3.1): a RANSAC support plane, removal of the plane and everything below
/// it or outside its extent, then bottom-up segmentation: supervoxels (pcl::SupervoxelClustering) merged
/// into objects by local convexity (pcl::LCCPSegmentation), small segments merged into their largest
/// neighbour (merge_small_segments(): LCCP's own merge in a fixed order). Output: one label per input point (0 =
/// support plane / background, 1..n = segments), so an organized cloud stays organized.

#include <pcl/ModelCoefficients.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/lccp_segmentation.h>
#include <pcl/segmentation/sac_segmentation.h>
#include <pcl/segmentation/supervoxel_clustering.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <set>
#include <vector>

#include "c2f/core/detail/timer.hpp"
#include "c2f/core/error.hpp"
#include "c2f/pcl/cloud.hpp"

namespace c2f::pcl_adapter {

/// Parameters of segment_scene(), in metres, with defaults for Kinect table-top scenes.
struct SegmentationParams {
  float plane_distance = 0.01f;               ///< RANSAC inlier distance of the support plane [m]
  int plane_iterations = 1000;                ///< RANSAC iterations of the plane fit
  float min_height = 0.008f;                  ///< keep points at least this far above the plane [m]
  float max_height = 0.5f;                    ///< ... and at most this far [m]
  float extent_margin = 0.02f;                ///< ... whose projection lies within the plane's extent plus this [m]
  float voxel_resolution = 0.008f;            ///< supervoxel voxel size [m]
  float seed_resolution = 0.03f;              ///< supervoxel seed spacing [m]
  float color_importance = 0.0f;              ///< supervoxel weights: colour ...
  float spatial_importance = 1.0f;            ///< ... distance ...
  float normal_importance = 4.0f;             ///< ... normal
  float concavity_tolerance = 10.0f;          ///< LCCP: concave edges up to this angle still merge [deg]
  float smoothness_threshold = 0.1f;          ///< LCCP smoothness check (share of the voxel resolution)
  std::uint32_t k_factor = 0;                 ///< LCCP k-convexity (0 = plain convexity)
  std::uint32_t min_segment_supervoxels = 3;  ///< segments of this many supervoxels or fewer merge into a neighbour
  std::size_t min_segment_points = 150;       ///< segments with fewer points go to the background
  /// OpenMP threads of the plane RANSAC: 1 (PCL's default) runs it serially, so the plane is the same on
  /// every run; 0 = all cores, n = n (PCL's parallel RANSAC, whose result depends on the threads' timing)
  int num_threads = 1;
};

/// Result of segment_scene().
struct SceneSegmentation {
  std::vector<std::uint32_t> labels;                ///< one per input point: 0 background, 1..num_segments
  std::size_t num_segments = 0;                     ///< segments found
  Eigen::Vector4f plane = Eigen::Vector4f::Zero();  ///< support plane (n, d), n towards the camera; zero without one
  std::size_t plane_inliers = 0;                    ///< points of the support plane
  std::size_t supervoxels = 0;                      ///< supervoxels before merging
  double plane_ms = 0, supervoxel_ms = 0, merge_ms = 0;  ///< time per step
};

/// LCCP's merge of small segments (pcl::LCCPSegmentation::mergeSmallSegments, PCL 1.13) done in a fixed order: the
/// supervoxels in ascending label order, the segments numbered 1, 2, ... in the order of their smallest supervoxel.
/// PCL visits its graph's nodes in the order of their addresses in memory, so in one process the same scene
/// can give other segments from one call to the next; in a fresh process that order is mostly the labels'.
/// A pass visits every supervoxel; one whose segment has `max_small` supervoxels or fewer and a neighbouring
/// segment moves, alone, to the neighbour with the most supervoxels if that one has at least as many as its own
/// segment (ties: the higher number), unless that neighbour has already moved away; the moved-from segment's
/// supervoxels are counted with the neighbour's from then on, so the rest of them usually follow. Neighbours are
/// found at the start of a pass; passes repeat while a small segment with neighbours remains (at most one pass per
/// supervoxel).
/// @param segment_of the segment of each supervoxel (keys: supervoxel labels; values: any segment names)
/// @param adjacency  pairs of adjacent supervoxels (either or both directions; unknown labels are ignored)
/// @param max_small  segments of this many supervoxels or fewer merge (SegmentationParams::min_segment_supervoxels)
/// @return the merged segment of each supervoxel (numbers from 1)
inline std::map<std::uint32_t, std::uint32_t> merge_small_segments(
    const std::map<std::uint32_t, std::uint32_t>& segment_of,
    const std::multimap<std::uint32_t, std::uint32_t>& adjacency, std::size_t max_small) {
  const std::size_t n = segment_of.size();
  std::vector<std::uint32_t> label;  // of supervoxel i, ascending
  label.reserve(n);
  for (const auto& kv : segment_of) label.push_back(kv.first);
  const auto index_of = [&](std::uint32_t l) {
    const auto it = std::lower_bound(label.begin(), label.end(), l);
    return it != label.end() && *it == l ? std::size_t(it - label.begin()) : n;
  };
  std::vector<std::set<std::size_t>> near(n);
  for (const auto& [a, b] : adjacency) {
    const std::size_t i = index_of(a), j = index_of(b);
    if (i == n || j == n || i == j) continue;
    near[i].insert(j);
    near[j].insert(i);
  }
  std::vector<std::uint32_t> seg(n);  // the segment of each supervoxel, numbered by first appearance
  std::map<std::uint32_t, std::set<std::size_t>> members;
  std::map<std::uint32_t, std::uint32_t> number;
  for (std::size_t i = 0; i < n; ++i) {
    seg[i] = number.emplace(segment_of.at(label[i]), std::uint32_t(number.size() + 1)).first->second;
    members[seg[i]].insert(i);
  }
  std::map<std::uint32_t, std::set<std::uint32_t>> neighbours;
  const auto find_neighbours = [&] {
    neighbours.clear();
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j : near[i])
        if (seg[i] != seg[j]) neighbours[seg[i]].insert(seg[j]);
  };
  find_neighbours();
  std::set<std::uint32_t> moved;  // segments merged into another (over all passes, as in PCL)
  for (std::size_t pass = 0; pass < n; ++pass) {
    bool again = false;
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t s = seg[i];
      const auto nb = neighbours.find(s);
      const std::size_t size = members[s].size();
      if (nb == neighbours.end() || size > max_small) continue;
      again = true;
      std::uint32_t best = s;
      std::size_t best_size = size;
      for (std::uint32_t t : nb->second) {
        const std::size_t ts = members[t].size();
        if (ts >= best_size) best = t, best_size = ts;
      }
      if (best == s || moved.count(best)) continue;
      seg[i] = best;
      moved.insert(s);
      members[best].insert(members[s].begin(), members[s].end());
    }
    for (std::uint32_t s : moved) members.erase(s);
    find_neighbours();
    if (!again) break;
  }
  std::map<std::uint32_t, std::uint32_t> out;
  for (std::size_t i = 0; i < n; ++i) out.emplace_hint(out.end(), label[i], seg[i]);
  return out;
}

namespace pcl_detail {

/// The support plane of `pts` by PCL's RANSAC (out.plane, normal towards the sensor, and out.plane_inliers) and the
/// points to segment (indices into pts): those between min_height and max_height above it, within its inliers'
/// extent; every point where no plane holds 3% of them.
template <class PointT>
std::vector<std::size_t> above_support_plane(const typename ::pcl::PointCloud<PointT>::Ptr& points,
                                             const Eigen::Vector3f& origin, const SegmentationParams& params,
                                             SceneSegmentation& out) {
  const ::pcl::PointCloud<PointT>& pts = *points;
  ::pcl::SACSegmentation<PointT> sac;
  sac.setOptimizeCoefficients(true);
  sac.setModelType(::pcl::SACMODEL_PLANE);
  sac.setMethodType(::pcl::SAC_RANSAC);
  sac.setDistanceThreshold(params.plane_distance);
  sac.setMaxIterations(params.plane_iterations);
  sac.setNumberOfThreads(params.num_threads == 1 ? -1 : std::max(0, params.num_threads));  // PCL: -1 serial, 0 auto
  sac.setInputCloud(points);
  ::pcl::PointIndices inliers;
  ::pcl::ModelCoefficients coef;
  sac.segment(inliers, coef);
  std::vector<std::size_t> keep;
  if (coef.values.size() != 4 || inliers.indices.size() < std::max<std::size_t>(3, pts.size() * 3 / 100)) {
    for (std::size_t i = 0; i < pts.size(); ++i) keep.push_back(i);
    return keep;
  }
  Eigen::Vector4f pl(coef.values[0], coef.values[1], coef.values[2], coef.values[3]);
  pl /= pl.head<3>().norm();
  if (pl.head<3>().dot(origin) + pl(3) < 0) pl = -pl;  // normal towards the camera
  out.plane = pl;
  out.plane_inliers = inliers.indices.size();
  // the plane's extent: its inliers' box in a frame on the plane
  const Eigen::Vector3f n = pl.head<3>();
  const Eigen::Vector3f u =
      (std::abs(n.x()) < 0.9f ? Eigen::Vector3f::UnitX() : Eigen::Vector3f::UnitY()).cross(n).normalized();
  const Eigen::Vector3f v = n.cross(u);
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(1e9f), hi = Eigen::Vector2f::Constant(-1e9f);
  for (int i : inliers.indices) {
    const Eigen::Vector3f p = pts[std::size_t(i)].getVector3fMap();
    const Eigen::Vector2f q(p.dot(u), p.dot(v));
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  lo.array() -= params.extent_margin;
  hi.array() += params.extent_margin;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3f p = pts[i].getVector3fMap();
    const float h = n.dot(p) + pl(3);
    const Eigen::Vector2f q(p.dot(u), p.dot(v));
    if (h >= params.min_height && h <= params.max_height && (q.array() >= lo.array()).all() &&
        (q.array() <= hi.array()).all())
      keep.push_back(i);
  }
  return keep;
}

/// Supervoxels of `objects` merged by LCCP: a label per point of `objects` (0: none); empty without supervoxels.
template <class PointT>
::pcl::PointCloud<::pcl::PointXYZL>::Ptr merged_supervoxels(const typename ::pcl::PointCloud<PointT>::Ptr& objects,
                                                            const SegmentationParams& params, SceneSegmentation& out) {
  auto t0 = detail::Clock::now();
  ::pcl::SupervoxelClustering<PointT> super(params.voxel_resolution, params.seed_resolution);
  super.setUseSingleCameraTransform(false);
  super.setInputCloud(objects);
  super.setColorImportance(params.color_importance);
  super.setSpatialImportance(params.spatial_importance);
  super.setNormalImportance(params.normal_importance);
  std::map<std::uint32_t, typename ::pcl::Supervoxel<PointT>::Ptr> clusters;
  super.extract(clusters);
  out.supervoxel_ms = detail::ms_since(t0);
  out.supervoxels = clusters.size();
  if (clusters.empty()) return nullptr;
  t0 = detail::Clock::now();
  std::multimap<std::uint32_t, std::uint32_t> adjacency;
  super.getSupervoxelAdjacency(adjacency);
  ::pcl::LCCPSegmentation<PointT> lccp;
  lccp.setConcavityToleranceThreshold(params.concavity_tolerance);
  lccp.setSanityCheck(true);
  lccp.setSmoothnessCheck(true, params.voxel_resolution, params.seed_resolution, params.smoothness_threshold);
  lccp.setKFactor(params.k_factor);
  lccp.setMinSegmentSize(0);  // its merge, in the order of its nodes' addresses: merge_small_segments instead
  lccp.setInputSupervoxels(clusters, adjacency);
  lccp.segment();
  std::map<std::uint32_t, std::uint32_t> segment_of;
  lccp.getSupervoxelToSegmentMap(segment_of);
  const std::map<std::uint32_t, std::uint32_t> merged =
      merge_small_segments(segment_of, adjacency, params.min_segment_supervoxels);
  ::pcl::PointCloud<::pcl::PointXYZL>::Ptr labeled = super.getLabeledCloud();
  for (auto& p : *labeled) {  // supervoxel labels start at 1: 0 (no supervoxel) is not in `merged`
    const auto it = merged.find(p.label);
    p.label = it != merged.end() ? it->second : 0;
  }
  out.merge_ms = detail::ms_since(t0);
  return labeled;
}

/// The merged labels back onto the input (out.labels; `input_index` maps a point of `labeled` to the input),
/// renumbered 1..n by size (largest first), segments under min_segment_points to the background.
inline void renumber_segments(const ::pcl::PointCloud<::pcl::PointXYZL>& labeled,
                              const std::vector<std::size_t>& input_index, std::size_t min_segment_points,
                              SceneSegmentation& out) {
  std::map<std::uint32_t, std::size_t> sizes;
  for (const auto& p : labeled)
    if (p.label != 0) ++sizes[p.label];
  std::vector<std::pair<std::size_t, std::uint32_t>> order;
  for (const auto& [l, s] : sizes)
    if (s >= min_segment_points) order.push_back({s, l});
  std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
    return a.first > b.first || (a.first == b.first && a.second < b.second);
  });
  std::map<std::uint32_t, std::uint32_t> renumber;
  for (std::size_t k = 0; k < order.size(); ++k) renumber[order[k].second] = std::uint32_t(k + 1);
  out.num_segments = order.size();
  const std::size_t n = std::min(labeled.size(), input_index.size());
  for (std::size_t k = 0; k < n; ++k) {
    const auto it = renumber.find(labeled[k].label);
    if (it != renumber.end()) out.labels[input_index[k]] = it->second;
  }
}

}  // namespace pcl_detail

/// Segments a scene. Without a support plane (fewer than 3% of the points fit one), every finite point
/// is segmented.
/// @throws c2f::invalid_argument when the cloud has no finite point or a parameter is not positive
template <class PointT>
SceneSegmentation segment_scene(const ::pcl::PointCloud<PointT>& cloud, const SegmentationParams& params = {}) {
  detail::require(params.plane_distance > 0 && params.voxel_resolution > 0 && params.seed_resolution > 0,
                  "segment_scene: plane_distance, voxel_resolution and seed_resolution must be > 0 [m]");
  SceneSegmentation out;
  out.labels.assign(cloud.size(), 0);
  const auto t0 = detail::Clock::now();
  const FinitePoints finite = finite_points(cloud, "the scene");
  typename ::pcl::PointCloud<PointT>::Ptr pts(new ::pcl::PointCloud<PointT>);
  pts->reserve(finite.index.size());
  for (std::size_t i : finite.index) pts->push_back(cloud[i]);
  const std::vector<std::size_t> keep =
      pcl_detail::above_support_plane<PointT>(pts, cloud.sensor_origin_.template head<3>(), params, out);
  out.plane_ms = detail::ms_since(t0);
  if (keep.size() < params.min_segment_points) return out;
  typename ::pcl::PointCloud<PointT>::Ptr objects(new ::pcl::PointCloud<PointT>);
  objects->reserve(keep.size());
  std::vector<std::size_t> input_index;  // of each point of `objects`
  input_index.reserve(keep.size());
  for (std::size_t i : keep) {
    objects->push_back((*pts)[i]);
    input_index.push_back(finite.index[i]);
  }
  const ::pcl::PointCloud<::pcl::PointXYZL>::Ptr labeled = pcl_detail::merged_supervoxels<PointT>(objects, params, out);
  if (labeled) pcl_detail::renumber_segments(*labeled, input_index, params.min_segment_points, out);
  return out;
}

}  // namespace c2f::pcl_adapter
