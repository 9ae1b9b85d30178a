#pragma once
// RGB-D frames rendered from meshes at known poses (examples/common/render.hpp), for the tests of
// model building: an object standing on a table, seen from cameras around it.
#include <Eigen/Geometry>
#include <cmath>
#include <string>
#include <vector>

#include "c2f/opencv/rgbd.hpp"
#include "examples/common/mesh.hpp"
#include "examples/common/render.hpp"

namespace c2f::test {

// camera looking from `eye` at `target`, world z up: T_camera_world (camera x right, y down, z forward)
inline Eigen::Isometry3f look_at(const Eigen::Vector3f& eye, const Eigen::Vector3f& target) {
  const Eigen::Vector3f z = (target - eye).normalized();
  const Eigen::Vector3f x = z.cross(Eigen::Vector3f::UnitZ()).normalized();
  const Eigen::Vector3f y = z.cross(x);
  Eigen::Isometry3f T_world_camera = Eigen::Isometry3f::Identity();
  T_world_camera.linear() << x, y, z;
  T_world_camera.translation() = eye;
  return T_world_camera.inverse();
}

// a rendered frame (Kinect-like noise) of the instances, as an opencv::RgbdFrame with float depth
inline opencv::RgbdFrame rendered_frame(const std::vector<synth::Instance>& inst, std::uint64_t seed,
                                        bool noise = true) {
  const synth::Camera cam;
  synth::RenderBuffers b(cam.width, cam.height);
  synth::render(inst, cam, b);
  synth::SensorModel sensor;
  sensor.noise = noise;
  synth::apply_sensor(b, cam, sensor, seed);
  opencv::RgbdFrame f;
  f.intrinsics = {cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy};
  f.depth = cv::Mat(cam.height, cam.width, CV_32FC1);
  f.color = cv::Mat(cam.height, cam.width, CV_8UC3);
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const std::size_t i = std::size_t(v) * std::size_t(cam.width) + std::size_t(u);
      f.depth.at<float>(v, u) = std::isfinite(b.depth[i]) ? b.depth[i] : 0.0f;
      const Eigen::Vector3f c = (b.colour[i] * 255.0f).cwiseMax(0.0f).cwiseMin(255.0f);
      f.color.at<cv::Vec3b>(v, u) = cv::Vec3b(std::uint8_t(c.z()), std::uint8_t(c.y()), std::uint8_t(c.x()));
    }
  f.name = "render_" + std::to_string(seed);
  return f;
}

// an object standing on a table at the world origin, seen from `n` cameras around it
struct TurntableSet {
  synth::Mesh object, table;
  Eigen::Isometry3f T_world_object = Eigen::Isometry3f::Identity(), T_world_table = Eigen::Isometry3f::Identity();
  std::vector<Eigen::Isometry3f> T_camera_world;
  std::vector<opencv::RgbdFrame> frames;
};

inline TurntableSet turntable(std::size_t n, float degrees_per_view, const synth::Mesh* object = nullptr) {
  TurntableSet s;
  s.object = object ? *object : synth::make_box("cereal_box", 0.19f, 0.07f, 0.26f, 101);
  s.table = synth::make_box("table", 1.4f, 1.0f, 0.03f, 7);
  const Eigen::AlignedBox3f ob = s.object.bounds(), tb = s.table.bounds();
  s.T_world_object.translation() = Eigen::Vector3f(-ob.center().x(), -ob.center().y(), -ob.min().z());
  s.T_world_table.translation() = Eigen::Vector3f(-tb.center().x(), -tb.center().y(), -tb.max().z());
  for (std::size_t v = 0; v < n; ++v) {
    const float az = float(v) * degrees_per_view * float(M_PI) / 180.0f, el = 35.0f * float(M_PI) / 180.0f;
    const Eigen::Vector3f target(0, 0, 0.5f * ob.sizes().z());
    const Eigen::Vector3f eye =
        target + 0.8f * Eigen::Vector3f(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    s.T_camera_world.push_back(look_at(eye, target));
    const Eigen::Isometry3f& T = s.T_camera_world.back();
    s.frames.push_back(rendered_frame({{&s.table, T * s.T_world_table, 0}, {&s.object, T * s.T_world_object, 1}}, v));
  }
  return s;
}

}  // namespace c2f::test
