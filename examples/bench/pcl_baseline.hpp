#pragma once
// The PCL way of recognising known objects, the baseline c2f is measured against: PCL's
// correspondence-grouping tutorial (normals, uniform-sampling keypoints, SHOTEstimationOMP,
// KdTreeFLANN<SHOT352> 1-NN matching with squared distance < 0.25, GeometricConsistencyGrouping, ICP
// of every instance, GlobalHypothesesVerification), looping over every model of the database: that
// loop is the NBNN-style cost LNBNN removes. Written against PCL's public API only; PCL's headers are
// parsed by pcl_baseline.cpp alone.
#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "c2f/pcl/workflow.hpp"

namespace c2f::bench {

/// The tutorial's parameters (its defaults in comments where the benchmark changes them to match c2f's).
struct BaselineParams {
  int normal_k = 10;                    ///< NormalEstimationOMP neighbours (the tutorial's 10)
  float model_keypoint_radius = 0.01f;  ///< UniformSampling on the models (tutorial: 0.01)
  float scene_keypoint_radius = 0.03f;  ///< ... on the scene (tutorial: 0.03)
  float shot_radius = 0.02f;            ///< SHOT support (tutorial: 0.02)
  float max_sq_dist = 0.25f;            ///< descriptor match acceptance (tutorial: 0.25)
  float cg_size = 0.01f;                ///< GeometricConsistencyGrouping consensus set resolution [m]
  float cg_thresh = 5.0f;               ///< ... minimum cluster size
  int icp_iterations = 5;               ///< ICP of every instance (tutorial: 5)
  float icp_max_distance = 0.005f;      ///< ... correspondence distance [m]
  float model_voxel = 0.003f;           ///< models of several views: their union on this voxel grid [m]
  // GlobalHypothesesVerification (tutorial values)
  float hv_resolution = 0.005f, hv_occupancy_grid = 0.01f, hv_inlier = 0.005f, hv_occlusion = 0.01f,
        hv_clutter_radius = 0.03f, hv_clutter_regularizer = 5.0f, hv_regularizer = 3.0f, hv_normals_radius = 0.05f;
  bool hv_detect_clutter = true;
  int threads = 0;  ///< OpenMP threads of normals and SHOT (0 = all cores); matching is the tutorial's loop
};

struct BaselineTimings {
  double normals = 0, keypoints = 0, shot = 0, matching = 0, grouping = 0, icp = 0, verification = 0, total = 0;
};

struct BaselineDetection {
  std::size_t object = 0;
  std::string name;
  Eigen::Matrix4f T_scene_model = Eigen::Matrix4f::Identity();
  std::size_t correspondences = 0;  ///< of its geometric-consistency cluster
};

struct BaselineResult {
  std::vector<BaselineDetection> detections;           ///< the instances verification kept
  std::vector<BaselineDetection> before_verification;  ///< every instance after ICP
  BaselineTimings timings;
  std::size_t scene_keypoints = 0, hypotheses = 0;
};

/// The models (their SHOT352 descriptors computed the tutorial's way, each view in the model frame)
/// and one KdTreeFLANN per model, built once; recognize() runs the tutorial on one scene.
class PclBaseline {
 public:
  /// @throws c2f::invalid_argument on unreadable model files, or a view with a label (build-model PCDs)
  PclBaseline(const std::vector<workflow::ModelSource>& models, const BaselineParams& params = {},
              const workflow::Log& log = {});
  ~PclBaseline();
  PclBaseline(const PclBaseline&) = delete;
  PclBaseline& operator=(const PclBaseline&) = delete;

  std::size_t num_models() const;
  /// Model keypoints with a descriptor, summed over the models.
  std::size_t num_descriptors() const;
  BaselineResult recognize(const workflow::Scene& scene) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace c2f::bench
