#pragma once
// `c2f build-model`: RGB-D frames -> model PCD + trajectory (OpenCV; compiled once in build_model.cpp).
#include <functional>
#include <string>

namespace c2f::workflow {

struct BuildModelOptions {
  std::string frames;         ///< folder: color/, depth/, a camera JSON
  std::string out;            ///< model PCD
  std::string trajectory;     ///< trajectory file (default: OUT with .pcd replaced by .trajectory.log)
  std::string gt_trajectory;  ///< optional: compare with this trajectory, aligned at the first frame
  bool no_plane = false;      ///< the frames are not of an object on a table
  float max_depth = 2.0f;     ///< [m]
  float crop_radius = 0.25f;  ///< [m], 0 = no crop
  double depth_scale = 1000.0;
  double ratio = 0.8;
};

/// Runs the model-building stage and prints a report per frame (and the errors against
/// gt_trajectory when given). Returns the process exit status.
/// @throws c2f::invalid_argument on unreadable input or when no frame can be used
int run_build_model(const BuildModelOptions& options, const std::function<void(const std::string&)>& log);

}  // namespace c2f::workflow
