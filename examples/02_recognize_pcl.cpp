// The smallest program a PCL user writes: train from model files, recognise a scene, print the poses. The
// same detections as `c2f train --models MODELS --out db.c2f` then `c2f recognize --db db.c2f --scene SCENE`.
//   02_recognize_pcl MODELS SCENE      (MODELS: a model file, a folder of them, or a BOP models folder)
#include <cstdio>

#include "c2f/pcl/workflow.hpp"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s MODELS SCENE\n", argv[0]);
    return 2;
  }
  namespace wf = c2f::workflow;
  wf::quiet_pcl_console();  // PCL warns about every NaN point of a camera's cloud
  try {
    const c2f::TrainedModels models = wf::train(wf::model_sources(argv[1]), wf::FeatureSettings{});
    const wf::SceneRecognizer recognizer(models);  // the tool's defaults: wf::scene_recognizer_defaults()
    const wf::SceneResult result = recognizer.recognize(wf::Scene::load(argv[2]));
    std::printf("%zu detection(s)\n", result.detections.size());
    for (const c2f::Detection& d : result.detections) {
      std::printf("%s score %.3f, T_scene_model =\n", d.name.c_str(), d.score);
      for (int r = 0; r < 4; ++r)
        std::printf("  %9.5f %9.5f %9.5f %9.5f\n", d.T_scene_model(r, 0), d.T_scene_model(r, 1), d.T_scene_model(r, 2),
                    d.T_scene_model(r, 3));
    }
    for (const std::string& w : result.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
    return 0;
  } catch (const c2f::invalid_argument& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
