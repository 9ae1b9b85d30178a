#pragma once
/// @file
/// The detections file of `c2f recognize --out` (JSON; part of the bop component, which brings nlohmann_json):
///
///     {"scene": "NAME.pcd",
///      "detections": [{"object": "milk", "T_scene_model": [16 numbers, row-major], "score": 0.83}, ...]}
///
/// T_scene_model maps model coordinates into the scene's (camera) frame, in metres. `c2f evaluate` reads it
/// back; BOP's results CSV (c2f/bop/dataset.hpp) is the other output format.

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace c2f::io {

/// A 4x4 pose as 16 numbers, row-major (the layout of the detections and ground-truth files).
inline nlohmann::json pose_json(const Eigen::Matrix4f& T) {
  nlohmann::json a = nlohmann::json::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) a.push_back(T(r, c));
  return a;
}

/// The detections of one scene as the JSON `c2f recognize --out` writes. `scene` names the scene (the
/// tool writes the scene file's name). Detection is any type with `name`, `T_scene_model` (Eigen::Matrix4f)
/// and `score` members, such as c2f::Detection.
template <class Detection>
nlohmann::json detections_json(const std::string& scene, const std::vector<Detection>& detections) {
  nlohmann::json out{{"scene", scene}, {"detections", nlohmann::json::array()}};
  for (const auto& d : detections)
    out["detections"].push_back(
        {{"object", d.name}, {"T_scene_model", pose_json(d.T_scene_model)}, {"score", d.score}});
  return out;
}

/// detections_json() as the tool's text: indented by two spaces, with a final newline.
template <class Detection>
std::string detections_text(const std::string& scene, const std::vector<Detection>& detections) {
  return detections_json(scene, detections).dump(2) + "\n";
}

}  // namespace c2f::io
