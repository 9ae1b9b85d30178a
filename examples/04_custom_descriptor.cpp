// 04_custom_descriptor: a descriptor of your own through the whole pipeline on PCL clouds: trained from a model
// file, recognised in a scene, c2f's Detection out. The descriptor here is PCL's FPFH (Rusu et al. 2009, 33-D; c2f
// trains SHOT); any type with dim(), support_radius() and compute() plugs in the same way (the descriptor concept:
// c2f::pcl_adapter::is_descriptor_type in c2f/pcl/features.hpp).
//   04_custom_descriptor MODEL SCENE [REFERENCE_POSE]
// MODEL and SCENE are PCD or PLY files (metres, or millimetres), MODEL a view of the object in its own frame; with a
// REFERENCE_POSE (4 lines of 4 numbers: the model's true T_scene_model) each detection is called correct or wrong
// (within 1 cm and 5 degrees of it, or not).
#include <pcl/common/common.h>
#include <pcl/features/fpfh_omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "c2f/pcl/features.hpp"
#include "c2f/pcl/pipeline.hpp"
#include "c2f/pcl/scene_cloud.hpp"

namespace my {
/// PCL's FPFH as a c2f descriptor type. Its rows are scaled to unit length, as SHOT's about are, so that the
/// matching thresholds of the defaults (MatchParams::max_sq_dist) mean the same for it.
struct Fpfh {
  float radius = 0.03f;  // [m]
  std::size_t dim() const { return 33; }
  float support_radius() const { return radius; }
  template <class PointT>
  c2f::DescriptorMatrix compute(const c2f::pcl_adapter::DescriptorInput<PointT>& in) const {
    // FPFH sums a histogram (SPFH) of every support point's own neighbourhood, so its time grows with the
    // support's density squared: it reads the support thinned to a tenth of its radius (a KD tree of its own)
    Eigen::Matrix3Xf xyz(3, Eigen::Index(in.surface->size()));
    for (std::size_t i = 0; i < in.surface->size(); ++i) xyz.col(Eigen::Index(i)) = (*in.surface)[i].getVector3fMap();
    typename pcl::PointCloud<PointT>::Ptr surface(new pcl::PointCloud<PointT>);
    pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
    for (std::size_t i : c2f::uniform_sample(xyz, in.radius / 10.0f)) {
      surface->push_back((*in.surface)[i]);
      normals->push_back((*in.surface_normals)[i]);
    }
    pcl::FPFHEstimationOMP<PointT, pcl::Normal, pcl::FPFHSignature33> est(unsigned(std::max(0, in.num_threads)));
    est.setRadiusSearch(in.radius);
    est.setSearchMethod(std::make_shared<pcl::search::KdTree<PointT>>());
    est.setInputCloud(in.keypoints);
    est.setSearchSurface(surface);
    est.setInputNormals(normals);
    pcl::PointCloud<pcl::FPFHSignature33> out;
    est.compute(out);
    c2f::DescriptorMatrix rows(Eigen::Index(out.size()), 33);
    for (std::size_t k = 0; k < out.size(); ++k) {
      auto row = rows.row(Eigen::Index(k));
      row = Eigen::Map<const Eigen::RowVectorXf>(out[k].histogram, 33);
      if (const float norm = row.norm(); norm > 0.0f) row /= norm;  // 0 (no neighbours) stays 0: c2f drops it
    }
    return rows;
  }
};
}  // namespace my

int main(int argc, char** argv) {
  if (argc != 3 && argc != 4) {
    std::fprintf(stderr, "usage: %s MODEL SCENE [REFERENCE_POSE]\n", argv[0]);
    return 2;
  }
  namespace pa = c2f::pcl_adapter;
  namespace wf = c2f::workflow;
  wf::quiet_pcl_console();  // PCL warns about every NaN point of a camera's cloud
  try {
    // PCD or PLY files read as the tool reads them (millimetres recognised), as PCL clouds of PointXYZRGBA
    const wf::Scene model_file = wf::Scene::load(argv[1]), scene_file = wf::Scene::load(argv[2]);
    const pcl::PointCloud<wf::PointT>::Ptr model = model_file.cloud().points, scene = scene_file.cloud().points;
    // The radii as the tool chooses them for SHOT: the support a quarter of the model's size (within 1-10 cm),
    // keypoints a quarter of that apart.
    Eigen::Vector4f lo, hi;
    pcl::getMinMax3D(*model, lo, hi);
    my::Fpfh fpfh;
    fpfh.radius = std::clamp((hi - lo).head<3>().norm() / 4.0f, 0.01f, 0.1f);
    pa::FeatureParams fp;
    fp.keypoint_radius = fpfh.radius / 4.0f;

    // Training: one surface (the model file is one view), its keypoints with their FPFH, the dense model.
    const pa::CloudFeatures mf = pa::extract_features(*model, fp, fpfh);
    c2f::FeatureDatabaseBuilder builder;
    const std::string name = std::filesystem::path(argv[1]).stem().string();  // as `c2f train` names it
    builder.add_surface(builder.add_object(name), pa::keypoint_cloud(mf), mf.descriptors);
    c2f::RecognizerParams params = wf::scene_recognizer_defaults();
    params.ppf_candidates = 0;  // poses from the descriptor's correspondences only, none from point pair features
    const c2f::Recognizer<c2f::BruteForceIndex> recognizer(builder.build<c2f::BruteForceIndex>(),
                                                           {pa::dense_surface(mf)}, params);

    // Recognition: the tool's segmentation of the scene, descriptors at keypoints of the segments only (their
    // supports the segments, not the table), then the Recognizer with the support plane the segmentation found.
    const wf::SceneResult seg = wf::segment(scene_file);
    fp.mask_support = true;
    const pa::CloudFeatures sf = pa::extract_features(*scene, fp, fpfh, &seg.labels);
    const std::vector<c2f::SceneSegment> segments = pa::make_segments(sf, seg.labels, scene->size());
    const std::vector<c2f::Detection> found = recognizer.recognize(segments, {}, nullptr, nullptr, &seg.support_plane);

    std::printf("FPFH radius %.3f m: %zu model keypoints, %zu scene keypoints in %zu segments (FPFH %.0f ms)\n",
                fpfh.radius, mf.keypoints.size(), sf.keypoints.size(), seg.num_segments, sf.descriptors_ms);
    std::printf("%zu detection(s)\n", found.size());
    const Eigen::Matrix4f reference = argc == 4 ? wf::read_pose(argv[3]) : Eigen::Matrix4f::Zero();
    for (const c2f::Detection& d : found) {
      std::printf("%s score %.3f, %zu RANSAC inliers, T_scene_model =\n", d.name.c_str(), d.score,
                  d.stats.ransac_inliers);
      for (int r = 0; r < 4; ++r)
        std::printf("  %9.5f %9.5f %9.5f %9.5f\n", d.T_scene_model(r, 0), d.T_scene_model(r, 1), d.T_scene_model(r, 2),
                    d.T_scene_model(r, 3));
      if (argc != 4) continue;
      const c2f::PoseError e = c2f::pose_error(d.T_scene_model, reference);
      const double deg = e.rotation * 180.0 / M_PI;
      std::printf("  %s: %.1f mm, %.2f deg from the reference pose\n",
                  deg <= 5.0 && e.translation <= 0.01 ? "correct" : "wrong", e.translation * 1000.0, deg);
    }
    return 0;
  } catch (const c2f::invalid_argument& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
