// Tests of the OpenCV adapter: RGB-D frames, SIFT back-projected to 3D, model building (frame-to-frame
// RANSAC + ICP, pose graph, support plane) against ground truth: the trajectory of
// ../shared/data/rgbd_sequence and views rendered from a mesh at known poses.

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "c2f/opencv/model_building.hpp"
#include "c2f/opencv/rgbd.hpp"
#include "c2f/opencv/sift.hpp"
#include "c2f/registration/plane_fit.hpp"
#include "c2f/registration/pose_graph.hpp"
#include "examples/common/mesh.hpp"
#include "examples/common/render.hpp"
#include "mesh_distance.hpp"
#include "rendered_frames.hpp"
#include "test_helpers.hpp"

namespace fs = std::filesystem;
using namespace c2f;
using namespace c2f::opencv;
using namespace c2f::test;

namespace {

const fs::path kSequence = fs::path(C2F_SOURCE_DIR) / ".." / "shared" / "data" / "rgbd_sequence";

// the 4x4 camera-to-world poses of a trajectory.log ("i i i+1" then 4 rows per frame)
std::vector<Eigen::Matrix4d> read_trajectory(const fs::path& file) {
  std::ifstream in(file);
  std::vector<Eigen::Matrix4d> out;
  int a, b, c;
  while (in >> a >> b >> c) {
    Eigen::Matrix4d T;
    for (int i = 0; i < 16; ++i) in >> T(i / 4, i % 4);
    out.push_back(T);
  }
  return out;
}

double rotation_deg(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle() * 180.0 / M_PI; }

}  // namespace

TEST_CASE("opencv: frame_points back-projects depth through the intrinsics and drops what is out of range",
          "[opencv]") {
  RgbdFrame f;
  f.intrinsics = {4, 3, 2.0, 2.0, 1.5, 1.0};
  f.depth = cv::Mat(3, 4, CV_16UC1, cv::Scalar(1500));
  f.depth.at<std::uint16_t>(0, 0) = 0;     // invalid
  f.depth.at<std::uint16_t>(2, 3) = 9000;  // 9 m: too far
  const cv::Mat xyz = frame_points(f, {0.1f, 4.0f});
  CHECK(std::isnan(xyz.at<cv::Vec3f>(0, 0)[2]));
  CHECK(std::isnan(xyz.at<cv::Vec3f>(2, 3)[2]));
  const cv::Vec3f p = xyz.at<cv::Vec3f>(1, 3);  // u = 3, v = 1
  CHECK(p[2] == Approx(1.5f));
  CHECK(p[0] == Approx((3 - 1.5) * 1.5 / 2.0));
  CHECK(p[1] == Approx(0.0f).margin(1e-6));
  f.depth = cv::Mat(2, 2, CV_16UC1);
  CHECK_THROWS_AS(frame_points(f), c2f::invalid_argument);  // sizes disagree with the intrinsics
  f.depth = cv::Mat(3, 4, CV_8UC1);
  CHECK_THROWS_WITH(frame_points(f), Catch::Contains("CV_16UC1 or CV_32FC1"));
}

TEST_CASE("opencv: camera JSON and frame folders are read, bad ones refused", "[opencv]") {
  const fs::path dir = c2f::test::scratch("opencv_files");
  fs::create_directories(dir);
  std::ofstream(dir / "bad.json") << "{\"width\": 640}";
  CHECK_THROWS_WITH(read_camera_json((dir / "bad.json").string()), Catch::Contains("height"));
  CHECK_THROWS_WITH(read_camera_json((dir / "missing.json").string()), Catch::Contains("no such file"));
  CHECK_THROWS_WITH(read_rgbd_folder(dir.string()), Catch::Contains("no 'color/' folder"));
  fs::remove_all(dir);
  if (!fs::exists(kSequence)) {
    WARN("../shared/data/rgbd_sequence is absent: the real-sequence checks are skipped");
    return;
  }
  const Intrinsics K = read_camera_json((kSequence / "camera_primesense.json").string());
  CHECK(K.width == 640);
  CHECK(K.fx == 525.0);
  CHECK(K.cx == 319.5);
  CHECK(K.cy == 239.5);
  const std::vector<RgbdFrame> frames = read_rgbd_folder(kSequence.string());
  REQUIRE(frames.size() == 5);
  CHECK(frames[0].depth.type() == CV_16UC1);
  CHECK(frames[0].color.type() == CV_8UC3);
}

TEST_CASE("opencv: SIFT keypoints are back-projected onto their pixel, without depth they are dropped and counted",
          "[opencv]") {
  synth::Mesh box = synth::make_box("box", 0.3f, 0.2f, 0.25f, 3);
  Eigen::Isometry3f T = look_at(Eigen::Vector3f(0.6f, -0.5f, 0.5f), Eigen::Vector3f(0, 0, 0.1f));
  RgbdFrame f = rendered_frame({{&box, T, 0}}, 1, false);
  const cv::Mat xyz = frame_points(f);
  const SiftFeatures s = sift_features(f.color, xyz);
  INFO("detected " << s.detected << ", kept " << s.size() << ", no depth " << s.dropped_no_depth << ", no normal "
                   << s.dropped_no_normal);
  REQUIRE(s.size() >= 50);
  CHECK(s.detected == s.size() + s.dropped_no_depth + s.dropped_no_normal);
  CHECK(s.dropped_no_depth > 0);  // the box's silhouette against empty background
  const Intrinsics& K = f.intrinsics;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const Eigen::Vector2d uv = K.project(s.points.col(Eigen::Index(i)).cast<double>());
    CHECK(std::abs(uv.x() - s.keypoints2d[i].pt.x) <= 0.51);
    CHECK(std::abs(uv.y() - s.keypoints2d[i].pt.y) <= 0.51);
    CHECK(s.descriptors.row(Eigen::Index(i)).norm() == Approx(1.0f).epsilon(1e-4));
    CHECK(s.normals.col(Eigen::Index(i)).dot(s.points.col(Eigen::Index(i))) < 0);  // faces the camera
  }
  // the normals are the box's faces: each within 5 degrees of one of the three visible face normals
  const Eigen::Matrix3f R = T.linear();
  std::size_t off = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const Eigen::Vector3f n = R.transpose() * s.normals.col(Eigen::Index(i));  // box frame
    off += n.cwiseAbs().maxCoeff() < std::cos(5.0f * float(M_PI) / 180.0f);
  }
  CHECK(double(off) < 0.1 * double(s.size()));  // edges and corners may tilt a few
  CHECK_THROWS_AS(sift_features(cv::Mat(), xyz), c2f::invalid_argument);
  CHECK_THROWS_AS(sift_features(f.color, cv::Mat(10, 10, CV_32FC3)), c2f::invalid_argument);
}

TEST_CASE("pose graph: exact edges pull perturbed poses onto the truth, a loop closure spreads a chain's drift",
          "[registration]") {
  std::vector<Eigen::Matrix4d> truth;
  for (int i = 0; i < 8; ++i) {  // a circle of poses
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    const double a = 2 * M_PI * i / 8.0;
    T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
    T.topRightCorner<3, 1>() = Eigen::Vector3d(std::sin(a), 0, 1 - std::cos(a));
    truth.push_back(T);
  }
  auto rel = [&](std::size_t i, std::size_t j) {
    return Eigen::Matrix4d(c2f::detail::inverse_rigid(truth[i]) * truth[j]);
  };
  c2f::detail::SplitMix64 rng(11);
  auto noise = [&](double t, double r) {  // a random small motion
    Eigen::Matrix4d N = Eigen::Matrix4d::Identity();
    const Eigen::Vector3d w(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
    const Eigen::Vector3d v(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
    N.topLeftCorner<3, 3>() = c2f::detail::so3_exp(2 * r * w);
    N.topRightCorner<3, 1>() = 2 * t * v;
    return N;
  };
  auto mean_error = [&](const std::vector<Eigen::Matrix4d>& P) {
    double s = 0;
    for (std::size_t i = 0; i < P.size(); ++i)
      s += (P[i].topRightCorner<3, 1>() - truth[i].topRightCorner<3, 1>()).norm();
    return s / double(P.size());
  };
  SECTION("exact edges") {
    std::vector<PoseGraphEdge> edges;
    for (std::size_t i = 1; i < 8; ++i) edges.push_back({i - 1, i, rel(i - 1, i), 1.0});
    edges.push_back({0, 7, rel(0, 7), 1.0});
    edges.push_back({2, 5, rel(2, 5), 1.0});
    std::vector<Eigen::Matrix4d> start = truth;
    for (std::size_t i = 1; i < 8; ++i) start[i] = truth[i] * noise(0.05, 0.05);
    const PoseGraphResult r = optimize_pose_graph(start, edges);
    INFO("start " << mean_error(start) << " m, refined " << mean_error(r.poses) << " m, " << r.iterations
                  << " iterations");
    CHECK(mean_error(r.poses) < 1e-6);
    CHECK(r.final_cost < 1e-8);
    CHECK(r.poses[0].isApprox(truth[0]));
  }
  SECTION("a noisy chain and an accurate loop closure") {
    double before = 0, after = 0;
    for (int trial = 0; trial < 5; ++trial) {
      std::vector<PoseGraphEdge> edges;
      std::vector<Eigen::Matrix4d> chain{truth[0]};
      for (std::size_t i = 1; i < 8; ++i) {
        const Eigen::Matrix4d Z = rel(i - 1, i) * noise(0.01, 0.01);
        edges.push_back({i - 1, i, Z, 1.0});
        chain.push_back(chain.back() * Z);
      }
      edges.push_back({0, 7, rel(0, 7), 1.0});
      const PoseGraphResult r = optimize_pose_graph(chain, edges);
      CHECK(r.final_cost < r.initial_cost);
      before += mean_error(chain);
      after += mean_error(r.poses);
    }
    INFO("mean position error: chain " << before / 5 << " m, refined " << after / 5 << " m");
    CHECK(after < 0.7 * before);
  }
  SECTION("bad edges are refused") {
    const std::vector<Eigen::Matrix4d> chain = truth;
    CHECK_THROWS_WITH(optimize_pose_graph(chain, {PoseGraphEdge{0, 9, rel(0, 1), 1.0}}),
                      Catch::Contains("names a node"));
    CHECK_THROWS_WITH(optimize_pose_graph(chain, {PoseGraphEdge{2, 2, rel(0, 1), 1.0}}), Catch::Contains("itself"));
    CHECK_THROWS_WITH(optimize_pose_graph(chain, {PoseGraphEdge{0, 1, rel(0, 1), 0.0}}), Catch::Contains("weight"));
    CHECK_THROWS_AS(optimize_pose_graph({}, {}), c2f::invalid_argument);
  }
}

TEST_CASE("plane fit: the plane among outliers, within a degree", "[registration]") {
  c2f::detail::SplitMix64 rng(5);
  const Eigen::Vector3f n = Eigen::Vector3f(0.1f, -0.3f, 1.0f).normalized();
  Eigen::Matrix3Xf pts(3, 3000);
  for (Eigen::Index i = 0; i < pts.cols(); ++i) {
    Eigen::Vector3f p(float(rng.uniform()) - 0.5f, float(rng.uniform()) - 0.5f, 0);
    if (i < 2000) {
      p.z() = (-n.x() * p.x() - n.y() * p.y() + 0.2f) / n.z() + 0.002f * (float(rng.uniform()) - 0.5f);
    } else {
      p.z() = float(rng.uniform());
    }
    pts.col(i) = p;
  }
  const Plane pl = fit_plane(pts);
  REQUIRE(pl.found);
  CHECK(std::abs(pl.normal.dot(n)) > std::cos(1.0f * float(M_PI) / 180.0f));
  CHECK(pl.inliers >= 2000);
  CHECK(pl.inliers < 2200);
  Eigen::Matrix3Xf bad = pts;
  bad(0, 5) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(fit_plane(bad), c2f::invalid_argument);
}

TEST_CASE("model building: the rgbd_sequence trajectory within 2 cm and 2 degrees of trajectory.log", "[opencv]") {
  if (!fs::exists(kSequence)) {
    WARN("../shared/data/rgbd_sequence is absent: skipped");
    return;
  }
  const std::vector<RgbdFrame> frames = read_rgbd_folder(kSequence.string());
  const std::vector<Eigen::Matrix4d> truth = read_trajectory(kSequence / "trajectory.log");
  REQUIRE(truth.size() == frames.size());
  ModelBuildingParams p;
  p.remove_plane = false;  // a room, not an object on a table
  p.range.max_depth = 4.0f;
  p.surface_spacing = 0.02f;
  p.surface_stride = 4;  // the trajectory is what is checked here: fewer surface points (faster under ASan)
  const BuiltModel m = build_model(frames, p);
  REQUIRE(m.surfaces.size() == frames.size());
  const Eigen::Matrix4d T0_inv = c2f::detail::inverse_rigid(truth[0]);
  const Eigen::Matrix4d E0_inv = c2f::detail::inverse_rigid(m.surfaces[0].T_model_camera.cast<double>());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const Eigen::Matrix4d gt = T0_inv * truth[i];                                      // camera i -> camera 0
    const Eigen::Matrix4d est = E0_inv * m.surfaces[i].T_model_camera.cast<double>();  // same, estimated
    const double dt = (gt.topRightCorner<3, 1>() - est.topRightCorner<3, 1>()).norm();
    const double dr = rotation_deg(gt.topLeftCorner<3, 3>().transpose() * est.topLeftCorner<3, 3>());
    INFO("frame " << i << ": " << dt * 1e3 << " mm, " << dr << " deg, " << m.frames[i].inliers << " inliers");
    CHECK(m.frames[i].registered);
    CHECK(dt < 0.02);
    CHECK(dr < 2.0);
  }
}

TEST_CASE("model building: rendered views of a box on a table give its surface within 3 mm, the table cut away",
          "[opencv]") {
  TurntableSet s = turntable(18, 20.0f);
  // a frame with no texture (a blank wall) and one looking away from the object are reported, not used
  RgbdFrame blank = s.frames[3];
  blank.color = blank.color.clone();
  blank.color.setTo(cv::Scalar(128, 128, 128));
  blank.name = "blank";
  s.frames.insert(s.frames.begin() + 4, blank);
  s.T_camera_world.insert(s.T_camera_world.begin() + 4, s.T_camera_world[3]);
  const synth::Mesh other = synth::make_box("other", 0.2f, 0.2f, 0.2f, 999);
  RgbdFrame away =
      rendered_frame({{&other, look_at(Eigen::Vector3f(0.5f, 0.5f, 0.5f), Eigen::Vector3f::Zero()), 0}}, 77);
  away.name = "away";
  s.frames.insert(s.frames.begin() + 10, away);
  s.T_camera_world.insert(s.T_camera_world.begin() + 10, s.T_camera_world[9]);
  ModelBuildingParams p;
  std::vector<std::string> log;
  const BuiltModel m = build_model(s.frames, p, [&](const std::string& l) { log.push_back(l); });
  for (const auto& l : log) UNSCOPED_INFO(l);
  REQUIRE(m.frames.size() == 20);
  CHECK_FALSE(m.frames[4].registered);
  CHECK_THAT(m.frames[4].problem, Catch::Contains("too little texture"));
  CHECK_FALSE(m.frames[10].registered);
  CHECK_THAT(m.frames[10].problem, Catch::Contains("too little overlap"));
  REQUIRE(m.surfaces.size() == 18);
  CHECK(m.loop_closed);
  REQUIRE(m.plane.found);
  // trajectory against the truth, aligned at the first frame
  const Eigen::Matrix4f T0 = s.T_camera_world[0].matrix();
  for (std::size_t k = 0; k < m.surfaces.size(); ++k) {
    const std::size_t i = m.surfaces[k].frame;
    const Eigen::Matrix4f gt = T0 * s.T_camera_world[i].inverse().matrix();  // camera i -> camera 0
    const Eigen::Matrix4f est = inverse_pose(m.surfaces[0].T_model_camera) * m.surfaces[k].T_model_camera;
    const PoseError e = pose_error(est, gt);
    INFO("frame " << i << ": " << e.translation * 1e3 << " mm, " << e.rotation * 180 / M_PI << " deg");
    CHECK(e.translation < 0.02);  // the bound for the real sequence
    CHECK(e.rotation * 180 / M_PI < 2.0);
  }
  // the model's points against the box: T_object_model = T_object_camera0 * T_camera0_model
  const Eigen::Matrix4f T_object_model = (s.T_world_object.inverse() * s.T_camera_world[0].inverse()).matrix() *
                                         inverse_pose(m.surfaces[0].T_model_camera);
  const synth::MeshDistance dist(s.object);
  std::vector<float> d;
  for (const auto& surf : m.surfaces)
    for (Eigen::Index j = 0; j < surf.cloud.points.cols(); j += 7)
      d.push_back(
          dist((T_object_model.topLeftCorner<3, 3>() * surf.cloud.points.col(j) + T_object_model.topRightCorner<3, 1>())
                   .eval()));
  REQUIRE(d.size() > 1000);
  std::sort(d.begin(), d.end());
  const float median = d[d.size() / 2];
  const float far = float(std::count_if(d.begin(), d.end(), [](float x) { return x > 0.01f; })) / float(d.size());
  INFO(d.size() << " points: median " << median * 1e3 << " mm, " << far * 100 << "% farther than 1 cm");
  CHECK(median < 0.003f);
  CHECK(far < 0.05f);  // the table and the background are gone
  // the object frame stands on the plane: the box's base at z ~ 0, its top at ~ 0.26 m
  float zmin = 1e9f, zmax = -1e9f;
  for (const auto& surf : m.surfaces) {
    zmin = std::min(zmin, surf.cloud.points.row(2).minCoeff());
    zmax = std::max(zmax, surf.cloud.points.row(2).maxCoeff());
  }
  CHECK(zmin > -0.005f);
  CHECK(zmin < 0.015f);  // the box's foot stands on the plane: its lowest kept points just above the cut
  CHECK(zmax == Approx(0.26f).margin(0.01f));
}

TEST_CASE("model building: bad input is refused", "[opencv]") {
  CHECK_THROWS_WITH(build_model({}), Catch::Contains("no frames"));
  RgbdFrame f;
  f.depth = cv::Mat(480, 640, CV_32FC1, cv::Scalar(1.0f));
  CHECK_THROWS_WITH(build_model({f}), Catch::Contains("no colour image"));
  ModelBuildingParams p;
  p.ratio = 1.5f;
  f.color = cv::Mat(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
  CHECK_THROWS_WITH(build_model({f}, p), Catch::Contains("ratio"));
  p = {};
  CHECK_THROWS_WITH(build_model({f, f}, p), Catch::Contains("no frame is usable"));  // no texture at all
  p.max_back = 0;
  CHECK_THROWS_WITH(build_model({f}, p), Catch::Contains("max_back"));
  p = {};
  p.range.min_depth = 3.0f;
  CHECK_THROWS_WITH(build_model({f}, p), Catch::Contains("depth range"));
  CHECK_THROWS_WITH(organized_normal(cv::Mat(4, 4, CV_32FC3), 9, 0), Catch::Contains("outside"));
  CHECK_THROWS_WITH(organized_normal(cv::Mat(4, 4, CV_8UC1), 0, 0), Catch::Contains("CV_32FC3"));
}
