#include "bench/pcl_baseline.hpp"

#include <pcl/common/transforms.h>
#include <pcl/correspondence.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/features/shot_omp.h>
#include <pcl/filters/filter.h>
#include <pcl/filters/uniform_sampling.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/recognition/cg/geometric_consistency.h>
#include <pcl/recognition/hv/hv_go.h>
#include <pcl/registration/icp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "c2f/core/detail/timer.hpp"
#include "c2f/core/error.hpp"
#include "c2f/pcl/scene_cloud.hpp"

namespace c2f::bench {
namespace {
using detail::Clock;
using detail::ms_since;
using PointT = pcl::PointXYZRGBA;
using Cloud = pcl::PointCloud<PointT>;
using Descriptors = pcl::PointCloud<pcl::SHOT352>;

/// The tutorial's features of one cloud: NaN removed, normals (k neighbours), uniform-sampling keypoints,
/// SHOT352 at the keypoints on the whole cloud.
struct Features {
  Cloud::Ptr cloud{new Cloud};
  pcl::PointCloud<pcl::Normal>::Ptr normals{new pcl::PointCloud<pcl::Normal>};
  Cloud::Ptr keypoints{new Cloud};
  Descriptors::Ptr descriptors{new Descriptors};
};

Features tutorial_features(const Cloud& input, float keypoint_radius, const BaselineParams& p, BaselineTimings* t) {
  Features f;
  auto t0 = Clock::now();
  pcl::Indices finite;
  pcl::removeNaNFromPointCloud(input, *f.cloud, finite);
  pcl::NormalEstimationOMP<PointT, pcl::Normal> ne(p.threads > 0 ? unsigned(p.threads) : 0u);
  ne.setKSearch(p.normal_k);
  ne.setInputCloud(f.cloud);
  ne.compute(*f.normals);
  if (t) t->normals = ms_since(t0);
  t0 = Clock::now();
  pcl::UniformSampling<PointT> us;
  us.setInputCloud(f.cloud);
  us.setRadiusSearch(keypoint_radius);
  us.filter(*f.keypoints);
  if (t) t->keypoints = ms_since(t0);
  t0 = Clock::now();
  pcl::SHOTEstimationOMP<PointT, pcl::Normal, pcl::SHOT352> shot(p.threads > 0 ? unsigned(p.threads) : 0u);
  shot.setRadiusSearch(p.shot_radius);
  shot.setInputCloud(f.keypoints);
  shot.setInputNormals(f.normals);
  shot.setSearchSurface(f.cloud);
  shot.compute(*f.descriptors);
  if (t) t->shot = ms_since(t0);
  return f;
}

/// The visible part of a posed model, as GlobalHypothesesVerification's occlusion reasoning means it
/// (addModels(models, true)): its self-occlusion on a 75 x 75 z-buffer (5 mm), then the scene's
/// occlusion on the scene's depth image (`threshold`). PCL 1.13's ZBuffering initialises only a quarter
/// of its depth map (fill_n over cx * cy, the image centre, instead of the size; valgrind: reads of
/// uninitialised memory), so its result depends on the heap's history: a process's first verify()
/// works, the second throws std::length_error here. This is the same reasoning, initialised.
Cloud::ConstPtr visible_part(const Cloud& model, const DepthImage& scene, float threshold) {
  Cloud::Ptr out(new Cloud);
  const int res = 75;
  const float c = float(res) / 2.f - 0.5f;
  float max_abs = 0;
  for (const PointT& p : model) max_abs = std::max({max_abs, std::abs(p.x / p.z), std::abs(p.y / p.z)});
  const float f = max_abs > 0 ? c / max_abs : 1.f;
  std::vector<float> depth(std::size_t(res * res), std::numeric_limits<float>::infinity());
  auto cell = [&](const PointT& p, int& u, int& v) {
    u = int(f * p.x / p.z + c), v = int(f * p.y / p.z + c);
    return u >= 0 && v >= 0 && u < res && v < res;
  };
  int u, v;
  for (const PointT& p : model)
    if (cell(p, u, v)) depth[std::size_t(u * res + v)] = std::min(depth[std::size_t(u * res + v)], p.z);
  for (const PointT& p : model) {
    if (!cell(p, u, v) || p.z - 0.005f > depth[std::size_t(u * res + v)]) continue;  // behind the model itself
    const long su = std::lround(scene.fx * p.x / p.z + scene.cx), sv = std::lround(scene.fy * p.y / p.z + scene.cy);
    if (su < 0 || sv < 0 || su >= scene.width || sv >= scene.height) continue;
    const float z = scene.at(int(su), int(sv));
    if (!std::isfinite(z) || p.z - threshold > z) continue;  // behind the scene's surface
    out->push_back(p);
  }
  return out;
}

struct Model {
  std::string name;
  Cloud::Ptr cloud{new Cloud};      ///< for ICP and verification, in the model frame
  Cloud::Ptr keypoints{new Cloud};  ///< in the model frame, one per descriptor
  Descriptors::Ptr descriptors{new Descriptors};
  pcl::KdTreeFLANN<pcl::SHOT352> match_search;
};
}  // namespace

struct PclBaseline::Impl {
  BaselineParams params;
  std::vector<std::unique_ptr<Model>> models;
};

PclBaseline::PclBaseline(const std::vector<workflow::ModelSource>& sources, const BaselineParams& params,
                         const workflow::Log& log)
    : impl_(std::make_unique<Impl>()) {
  impl_->params = params;
  for (const workflow::ModelSource& src : sources) {
    auto m = std::make_unique<Model>();
    m->name = src.name;
    Cloud::Ptr all(new Cloud);
    for (const workflow::ModelView& v : src.views) {
      detail::require(v.label < 0, "the PCL baseline reads model views from files, not labelled build-model PCDs ('",
                      v.file, "')");
      const workflow::Scene view = workflow::Scene::load(v.file);
      const Features f = tutorial_features(*view.cloud().points, params.model_keypoint_radius, params, nullptr);
      const Eigen::Matrix4f T_model_view = v.T_view_model.inverse();
      Cloud keys, pts;
      pcl::transformPointCloud(*f.keypoints, keys, T_model_view);
      pcl::transformPointCloud(*f.cloud, pts, T_model_view);
      for (std::size_t k = 0; k < f.descriptors->size(); ++k) {
        if (!std::isfinite((*f.descriptors)[k].descriptor[0])) continue;  // the tutorial's check
        m->keypoints->push_back(keys[k]);
        m->descriptors->push_back((*f.descriptors)[k]);
      }
      *all += pts;
    }
    if (src.views.size() > 1) {
      pcl::VoxelGrid<PointT> vg;
      vg.setInputCloud(all);
      vg.setLeafSize(params.model_voxel, params.model_voxel, params.model_voxel);
      vg.filter(*m->cloud);
    } else {
      m->cloud = all;
    }
    detail::require(!m->descriptors->empty(), "PCL baseline: model '", src.name, "' has no valid descriptor");
    m->match_search.setInputCloud(m->descriptors);
    if (log)
      log("PCL baseline: model '" + src.name + "': " + std::to_string(m->descriptors->size()) + " descriptors, " +
          std::to_string(m->cloud->size()) + " points");
    impl_->models.push_back(std::move(m));
  }
}

PclBaseline::~PclBaseline() = default;

std::size_t PclBaseline::num_models() const { return impl_->models.size(); }

std::size_t PclBaseline::num_descriptors() const {
  std::size_t n = 0;
  for (const auto& m : impl_->models) n += m->descriptors->size();
  return n;
}

BaselineResult PclBaseline::recognize(const workflow::Scene& sc) const {
  const BaselineParams& p = impl_->params;
  BaselineResult r;
  const auto t_all = Clock::now();
  const Features scene = tutorial_features(*sc.cloud().points, p.scene_keypoint_radius, p, &r.timings);
  r.scene_keypoints = scene.keypoints->size();

  struct Instance {
    std::size_t model;
    Eigen::Matrix4f T;
    std::size_t correspondences;
  };
  std::vector<Instance> instances;
  std::vector<Cloud::ConstPtr> registered;
  for (std::size_t mi = 0; mi < impl_->models.size(); ++mi) {  // the loop over every model
    const Model& m = *impl_->models[mi];
    // 1-NN of every scene descriptor among the model's (the tutorial's loop)
    auto t0 = Clock::now();
    pcl::CorrespondencesPtr corrs(new pcl::Correspondences);
    pcl::Indices idx(1);
    std::vector<float> sq(1);
    for (std::size_t i = 0; i < scene.descriptors->size(); ++i) {
      if (!std::isfinite((*scene.descriptors)[i].descriptor[0])) continue;
      if (m.match_search.nearestKSearch((*scene.descriptors)[i], 1, idx, sq) == 1 && sq[0] < p.max_sq_dist)
        corrs->push_back(pcl::Correspondence(idx[0], int(i), sq[0]));
    }
    r.timings.matching += ms_since(t0);
    // geometric consistency grouping
    t0 = Clock::now();
    std::vector<Eigen::Matrix4f, Eigen::aligned_allocator<Eigen::Matrix4f>> poses;
    std::vector<pcl::Correspondences> clusters;
    pcl::GeometricConsistencyGrouping<PointT, PointT> gc;
    gc.setGCSize(p.cg_size);
    gc.setGCThreshold(p.cg_thresh);
    gc.setInputCloud(m.keypoints);
    gc.setSceneCloud(scene.keypoints);
    gc.setModelSceneCorrespondences(corrs);
    gc.recognize(poses, clusters);
    r.timings.grouping += ms_since(t0);
    // ICP of every instance onto the scene
    t0 = Clock::now();
    for (std::size_t k = 0; k < poses.size(); ++k) {
      Cloud::Ptr instance(new Cloud);
      pcl::transformPointCloud(*m.cloud, *instance, poses[k]);
      pcl::IterativeClosestPoint<PointT, PointT> icp;
      icp.setMaximumIterations(p.icp_iterations);
      icp.setMaxCorrespondenceDistance(p.icp_max_distance);
      icp.setInputTarget(scene.cloud);
      icp.setInputSource(instance);
      Cloud::Ptr aligned(new Cloud);
      icp.align(*aligned);
      instances.push_back({mi, icp.getFinalTransformation() * poses[k], clusters[k].size()});
      registered.push_back(aligned);
    }
    r.timings.icp += ms_since(t0);
  }
  r.hypotheses = instances.size();
  for (const Instance& in : instances)
    r.before_verification.push_back({in.model, impl_->models[in.model]->name, in.T, in.correspondences});
  // global hypotheses verification over every instance of every model
  if (!registered.empty()) {
    const auto t0 = Clock::now();
    pcl::GlobalHypothesesVerification<PointT, PointT> hv;
    // parameters first: setSceneCloud() downsamples at the resolution, addModels() reasons at the
    // occlusion threshold, each with the value set at the time
    hv.setResolution(p.hv_resolution);
    hv.setResolutionOccupancyGrid(p.hv_occupancy_grid);
    hv.setInlierThreshold(p.hv_inlier);
    hv.setOcclusionThreshold(p.hv_occlusion);
    hv.setRegularizer(p.hv_regularizer);
    hv.setRadiusClutter(p.hv_clutter_radius);
    hv.setClutterRegularizer(p.hv_clutter_regularizer);
    hv.setDetectClutter(p.hv_detect_clutter);
    hv.setRadiusNormals(p.hv_normals_radius);
    hv.setSceneCloud(scene.cloud);
    const DepthImage depth = workflow::depth_image(sc);
    if (!depth.empty()) {
      std::vector<Cloud::ConstPtr> visible;
      for (const auto& m : registered) visible.push_back(visible_part(*m, depth, p.hv_occlusion));
      hv.addModels(visible, false);      // the visible parts, reasoned here (see visible_part) ...
      hv.addCompleteModels(registered);  // ... and the complete models, as addModels(registered, true) sets them
    } else {
      hv.addModels(registered, true);  // unorganized scene: PCL's own reasoning
    }
    hv.verify();
    std::vector<bool> mask;
    hv.getMask(mask);
    for (std::size_t k = 0; k < instances.size() && k < mask.size(); ++k)
      if (mask[k])
        r.detections.push_back({instances[k].model, impl_->models[instances[k].model]->name, instances[k].T,
                                instances[k].correspondences});
    r.timings.verification = ms_since(t0);
  }
  r.timings.total = ms_since(t_all);
  return r;
}

}  // namespace c2f::bench
