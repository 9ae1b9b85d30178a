// The PCL workflow from an installed c2f, header-only: train from model files, recognise a scene, write
// the detections as `c2f recognize --out` does (the test compares the two files).
//   consumer_pcl MODELS SCENE OUT.json
#include <c2f/io/detections.hpp>
#include <c2f/pcl/workflow.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s MODELS SCENE OUT.json\n", argv[0]);
    return 2;
  }
  namespace wf = c2f::workflow;
  try {
    const c2f::TrainedModels models = wf::train(wf::model_sources(argv[1]), wf::FeatureSettings{});
    const wf::SceneRecognizer recognizer(models);
    const wf::SceneResult result = recognizer.recognize(wf::Scene::load(argv[2]));
    std::ofstream(argv[3]) << c2f::io::detections_text(std::filesystem::path(argv[2]).filename().string(),
                                                       result.detections);
    std::printf("consumer_pcl: %zu detection(s)\n", result.detections.size());
    return 0;
  } catch (const c2f::invalid_argument& e) {
    std::fprintf(stderr, "consumer_pcl: %s\n", e.what());
    return 1;
  }
}
