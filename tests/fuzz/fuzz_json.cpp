// libFuzzer harness: the JSON and CSV files c2f reads: detections and ground truth (c2f evaluate), and the
// BOP files (models_info.json, scene_camera.json, scene_gt.json, a results CSV). The first byte picks the
// reader, the rest is the file.
#include "c2f/bop/dataset.hpp"
#include "common/evaluate.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const int reader = data[0] % 6;
  const std::string path = c2f::fuzz::as_file(data + 1, size - 1, reader == 5 ? "input.csv" : "input.json");
  c2f::fuzz::expect_clear_error_or_result([&] {
    switch (reader) {
      case 0: {
        const auto gt = c2f::eval::load_ground_truth(path);
        for (const auto& o : gt.objects) c2f::eval::pose_errors(o.T_scene_model, o);
        break;
      }
      case 1:
        c2f::eval::load_detections(path);
        break;
      case 2:
        c2f::bop::read_models_info(path);
        break;
      case 3:
        c2f::bop::read_scene_camera(path);
        break;
      case 4:
        c2f::bop::read_scene_gt(path);
        break;
      default:
        c2f::bop::read_results_csv(path);
        break;
    }
  });
  return 0;
}
