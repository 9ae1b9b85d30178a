#include "build_model.hpp"

#include <cstdio>
#include <filesystem>

#include "c2f/opencv/model_building.hpp"
#include "model_files.hpp"

namespace c2f::workflow {

int run_build_model(const BuildModelOptions& o, const std::function<void(const std::string&)>& log) {
  namespace fs = std::filesystem;
  detail::require(!o.out.empty(), "build-model: --out is required");
  const std::vector<opencv::RgbdFrame> frames = opencv::read_rgbd_folder(o.frames, o.depth_scale);
  log("build-model: " + std::to_string(frames.size()) + " frames from '" + o.frames + "'");
  opencv::ModelBuildingParams p;
  p.remove_plane = !o.no_plane;
  p.range.max_depth = o.max_depth;
  p.crop_radius = o.crop_radius;
  p.ratio = float(o.ratio);
  if (o.no_plane) p.surface_spacing = 0.005f;  // a room: coarser surfaces
  const opencv::BuiltModel m = opencv::build_model(frames, p, log);

  std::printf("%-5s %-12s %8s %9s %7s %7s %6s  %s\n", "frame", "name", "points", "keypoints", "matches", "inliers",
              "ICP", "status");
  std::size_t left_out = 0;
  for (const auto& r : m.frames) {
    left_out += !r.registered;
    std::printf(
        "%-5zu %-12s %8zu %9zu %7zu %7zu %5.0f%%  %s\n", r.frame, r.name.c_str(), r.valid_points, r.keypoints,
        r.matches, r.inliers, 100 * r.icp_inlier_ratio,
        r.registered ? (r.problem.empty() ? "ok" : ("ok; " + r.problem).c_str()) : ("left out: " + r.problem).c_str());
  }
  std::vector<LabelledSurface> surfaces;
  std::vector<std::size_t> ids;
  std::vector<Eigen::Matrix4d> poses;
  for (std::size_t k = 0; k < m.surfaces.size(); ++k) {
    const auto& s = m.surfaces[k];
    surfaces.push_back({std::uint32_t(k), s.cloud.points, s.cloud.normals, s.rgb});
    ids.push_back(s.frame);
    poses.push_back(s.T_model_camera.cast<double>());
  }
  write_model_pcd(o.out, surfaces);
  std::string traj = o.trajectory;
  if (traj.empty())
    traj = (fs::path(o.out).parent_path() / (fs::path(o.out).stem().string() + ".trajectory.log")).string();
  write_trajectory(traj, ids, poses);
  std::printf("model: %zu of %zu frames (%zu left out), %zu points, %s, loop %s -> '%s', trajectory '%s'\n",
              m.surfaces.size(), frames.size(), left_out, m.num_points(),
              m.plane.found ? "support plane removed" : "no plane step", m.loop_closed ? "closed" : "not closed",
              o.out.c_str(), traj.c_str());

  if (!o.gt_trajectory.empty()) {
    std::vector<std::size_t> gt_ids;
    std::vector<Eigen::Matrix4d> gt;
    read_trajectory(o.gt_trajectory, gt_ids, gt);
    auto find = [&](std::size_t id) -> const Eigen::Matrix4d* {
      for (std::size_t i = 0; i < gt_ids.size(); ++i)
        if (gt_ids[i] == id) return &gt[i];
      return nullptr;
    };
    const Eigen::Matrix4d* g0 = find(ids.front());
    detail::require(g0, "--gt-trajectory '", o.gt_trajectory, "' has no pose for frame ", ids.front());
    double worst_t = 0, worst_r = 0;
    std::printf("errors against '%s', aligned at frame %zu:\n", o.gt_trajectory.c_str(), ids.front());
    for (std::size_t k = 0; k < ids.size(); ++k) {
      const Eigen::Matrix4d* gk = find(ids[k]);
      if (!gk) continue;
      const Eigen::Matrix4d G = detail::inverse_rigid(*g0) * *gk;
      const Eigen::Matrix4d E = detail::inverse_rigid(poses.front()) * poses[k];
      const double dt = (G.topRightCorner<3, 1>() - E.topRightCorner<3, 1>()).norm();
      const double dr =
          Eigen::AngleAxisd(G.topLeftCorner<3, 3>().transpose() * E.topLeftCorner<3, 3>()).angle() * 180.0 / M_PI;
      worst_t = std::max(worst_t, dt), worst_r = std::max(worst_r, dr);
      std::printf("  frame %zu: translation %.2f mm, rotation %.3f deg\n", ids[k], 1e3 * dt, dr);
    }
    std::printf("  worst: %.2f mm, %.3f deg\n", 1e3 * worst_t, worst_r);
  }
  return 0;
}

}  // namespace c2f::workflow
