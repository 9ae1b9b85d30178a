#pragma once
/// @file
/// The images of a BOP data set as RGB-D frames (c2f/bop/dataset.hpp reads the rest of the layout):
/// `SCENE/rgb/IMAGE.png` (or gray/, .jpg, .tif) and the 16-bit `SCENE/depth/IMAGE.png` with the image's
/// scene_camera.json entry (cam_K, depth_scale). Needs the targets c2f::opencv and c2f::bop.

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "c2f/bop/dataset.hpp"
#include "c2f/opencv/rgbd.hpp"

namespace c2f::opencv {

/// The image ids of a BOP scene: those of its scene_camera.json that have a depth image, ascending.
/// @throws c2f::invalid_argument when the scene has no scene_camera.json or no image
inline std::vector<int> bop_image_ids(const std::string& scene_dir) {
  namespace fs = std::filesystem;
  const auto cameras = bop::read_scene_camera((fs::path(scene_dir) / "scene_camera.json").string());
  std::vector<int> ids;
  for (const auto& [id, cam] : cameras)
    if (!bop::image_file(scene_dir, "depth", id).empty()) ids.push_back(id);
  ::c2f::detail::require(!ids.empty(), "bop_image_ids: scene '", scene_dir,
                         "' has no depth image of an id in its scene_camera.json");
  return ids;
}

/// Reads image `im_id` of a BOP scene: depth/ (16-bit, PNG value x depth_scale = mm) and rgb/ (or gray/,
/// turned to 3 channels; no colour when there is neither) with the camera of scene_camera.json.
/// @throws c2f::invalid_argument on a missing or undecodable image, or no camera entry for the id
inline RgbdFrame read_bop_image(const std::string& scene_dir, int im_id, const bop::ImageCamera& camera) {
  const char* fn = "read_bop_image: ";
  const std::string depth = bop::image_file(scene_dir, "depth", im_id);
  ::c2f::detail::require(!depth.empty(), fn, "scene '", scene_dir, "' has no depth image ", im_id);
  std::string colour = bop::image_file(scene_dir, "rgb", im_id);
  if (colour.empty()) colour = bop::image_file(scene_dir, "gray", im_id);
  const cv::Mat d = cv::imread(depth, cv::IMREAD_ANYDEPTH);
  ::c2f::detail::require(!d.empty(), fn, "cannot decode depth image '", depth, "'");
  ::c2f::detail::require(d.type() == CV_16UC1, fn, "depth image '", depth, "' must be 16-bit (BOP's depth PNG)");
  Intrinsics K;
  K.width = d.cols, K.height = d.rows;
  K.fx = camera.fx, K.fy = camera.fy, K.cx = camera.cx, K.cy = camera.cy;
  RgbdFrame f = read_rgbd_frame(colour, depth, K, 1000.0 / camera.depth_scale);
  f.name = std::filesystem::path(depth).stem().string();
  return f;
}

/// Reads image `im_id` of a BOP scene with its own scene_camera.json.
inline RgbdFrame read_bop_image(const std::string& scene_dir, int im_id) {
  const auto cameras = bop::read_scene_camera((std::filesystem::path(scene_dir) / "scene_camera.json").string());
  const auto it = cameras.find(im_id);
  ::c2f::detail::require(it != cameras.end(), "read_bop_image: scene '", scene_dir,
                         "' has no scene_camera.json entry for image ", im_id);
  return read_bop_image(scene_dir, im_id, it->second);
}

}  // namespace c2f::opencv
