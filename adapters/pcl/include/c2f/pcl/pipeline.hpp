#pragma once
/// @file
/// Glue between PCL clouds and c2f::Recognizer: scene segments from extracted features and labels.
/// Training from model files and recognising scene files, as the tool does: c2f/pcl/workflow.hpp.

#include <pcl/point_cloud.h>

#include <cstddef>
#include <cstdint>
#include <map>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/pcl/features.hpp"
#include "c2f/pipeline/recognizer.hpp"

namespace c2f::pcl_adapter {

/// The SceneSegments of a scene: segment s holds the surface points labelled s and the keypoints
/// among them (labels: one per input point, 0 = background, as segment_scene() gives). With empty
/// labels, the whole surface is one segment. Segments get the surface's colours when it has them.
/// @throws c2f::invalid_argument when labels is not empty and not one per input point
inline std::vector<SceneSegment> make_segments(const CloudFeatures& f, const std::vector<std::uint32_t>& labels,
                                               std::size_t num_input_points) {
  detail::require(labels.empty() || labels.size() == num_input_points, "make_segments: ", labels.size(), " labels for ",
                  num_input_points, " points");
  auto label_of = [&](std::size_t surface_point) -> std::uint32_t {
    return labels.empty() ? 1u : labels[f.surface_index[surface_point]];
  };
  std::uint32_t max_label = labels.empty() ? 1u : 0u;
  for (std::uint32_t l : labels) max_label = std::max(max_label, l);
  std::vector<SceneSegment> segs(max_label);
  std::vector<std::vector<std::size_t>> dense(max_label), keys(max_label);
  for (std::size_t k : f.dense)
    if (const std::uint32_t l = label_of(k)) dense[l - 1].push_back(k);
  for (std::size_t r = 0; r < f.keypoints.size(); ++r)
    if (const std::uint32_t l = label_of(f.keypoints[r])) keys[l - 1].push_back(r);
  for (std::size_t s = 0; s < max_label; ++s) {
    SceneSegment& seg = segs[s];
    PointNormalCloud surface = select_points(f.surface, dense[s]);
    seg.points = std::move(surface.points);
    seg.normals = std::move(surface.normals);
    if (f.colours.cols() > 0) {
      seg.colours.resize(3, Eigen::Index(dense[s].size()));
      for (std::size_t j = 0; j < dense[s].size(); ++j)
        seg.colours.col(Eigen::Index(j)) = f.colours.col(Eigen::Index(dense[s][j]));
    }
    seg.keypoints.resize(3, Eigen::Index(keys[s].size()));
    seg.descriptors.resize(Eigen::Index(keys[s].size()), f.descriptors.cols());
    for (std::size_t j = 0; j < keys[s].size(); ++j) {
      seg.keypoints.col(Eigen::Index(j)) = f.surface.points.col(Eigen::Index(f.keypoints[keys[s][j]]));
      seg.descriptors.row(Eigen::Index(j)) = f.descriptors.row(Eigen::Index(keys[s][j]));
    }
  }
  return segs;
}

}  // namespace c2f::pcl_adapter
