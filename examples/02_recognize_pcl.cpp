// The smallest program a PCL user writes: load a model and a scene, train, recognise, print poses.
//   02_recognize_pcl model.pcd scene.pcd
#include <pcl/console/print.h>
#include <pcl/point_types.h>

#include <cstdio>
#include <filesystem>

#include "c2f/c2f.hpp"
#include "c2f/pcl/features.hpp"
#include "c2f/pcl/io.hpp"
#include "c2f/pcl/pipeline.hpp"
#include "c2f/pcl/segmentation.hpp"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s model.pcd scene.pcd\n", argv[0]);
    return 2;
  }
  namespace pa = c2f::pcl_adapter;
  pcl::console::setVerbosityLevel(pcl::console::L_ERROR);  // SHOT warns for every keypoint without a frame
  try {
    const auto model = pa::load_cloud<pcl::PointXYZRGBA>(argv[1]);
    const auto scene = pa::load_cloud<pcl::PointXYZRGBA>(argv[2]);

    // train: keypoints + SHOT of the model, one surface, and its dense surface for ICP / verification
    const pa::CloudFeatures mf = pa::extract_features(*model);
    c2f::FeatureDatabaseBuilder builder;
    builder.add_surface(builder.add_object(std::filesystem::path(argv[1]).stem().string()), pa::keypoint_cloud(mf),
                        mf.descriptors);
    const c2f::Recognizer<c2f::BruteForceIndex> recognizer(builder.build<c2f::BruteForceIndex>(),
                                                           {pa::dense_surface(mf)});

    // recognise: segments, the same features on them, then coarse + fine + validation
    const pa::SceneSegmentation seg = pa::segment_scene(*scene);
    const pa::CloudFeatures sf = pa::extract_features(*scene, {}, &seg.labels);  // keypoints in segments only
    const auto detections = recognizer.recognize(pa::make_segments(sf, seg.labels, scene->size()));

    std::printf("%zu detection(s)\n", detections.size());
    for (const c2f::Detection& d : detections) {
      std::printf("%s score %.3f, T_scene_model =\n", d.name.c_str(), d.score);
      for (int r = 0; r < 4; ++r)
        std::printf("  %9.5f %9.5f %9.5f %9.5f\n", d.T_scene_model(r, 0), d.T_scene_model(r, 1), d.T_scene_model(r, 2),
                    d.T_scene_model(r, 3));
    }
    return 0;
  } catch (const c2f::invalid_argument& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
