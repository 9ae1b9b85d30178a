// Tests of `c2f evaluate` (examples/common/evaluate.hpp): Table 1 counts, errors up to symmetry, per-axis
// errors, ADD-S, and refusal of malformed files.
#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "c2f/core/error.hpp"
#include "examples/common/evaluate.hpp"
#include "examples/common/mesh.hpp"
#include "test_helpers.hpp"

using namespace c2f::eval;
namespace fs = std::filesystem;

namespace {
Eigen::Matrix4d pose(double yaw_deg, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                            Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.topRightCorner<3, 1>() = t;
  return T;
}
Eigen::Matrix4d turn_about_model_z(const Eigen::Matrix4d& T, double deg, const Eigen::Vector3d& centre) {
  Eigen::Matrix4d S = Eigen::Matrix4d::Identity();
  S.topLeftCorner<3, 3>() = Eigen::AngleAxisd(deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  S.topRightCorner<3, 1>() = centre - S.topLeftCorner<3, 3>() * centre;
  return T * S;
}
GtObject gt(const std::string& name, const Eigen::Matrix4d& T) {
  GtObject g;
  g.object = name;
  g.T_scene_model = T;
  return g;
}
}  // namespace

TEST_CASE("evaluate: true positives, false positives and misses as Table 1 counts them", "[evaluate]") {
  GtScene g{"s0", {}};
  GtObject box = gt("box", pose(10, {0.1, 0.0, 0.9}));
  GtObject can = gt("can", pose(-30, {-0.1, 0.05, 1.0}));
  can.symmetry_order = -1;
  can.symmetry_centre = {0.01, -0.02, 0};
  GtObject mug = gt("mug", pose(90, {0.0, 0.1, 0.8}));
  g.objects = {box, can, mug};
  DetScene d{"s0", {}};
  Eigen::Matrix4d box_det = box.T_scene_model;
  box_det(0, 3) += 0.003;                         // 3 mm along camera x
  d.detections.push_back({"box", box_det, 0.9});  // TP
  d.detections.push_back(
      {"can", turn_about_model_z(can.T_scene_model, 75, can.symmetry_centre), 0.8});  // TP up to symmetry
  d.detections.push_back({"box", box.T_scene_model, 0.5});                            // a second box: FP
  d.detections.push_back(
      {"mug", turn_about_model_z(mug.T_scene_model, 30, {0, 0, 0}), 0.7});  // 30 deg off: FP, mug missed
  d.detections.push_back({"cup", mug.T_scene_model, 0.6});                  // not in the scene: FP
  const EvalResult r = evaluate({g}, {d});
  CHECK(r.tp == 2);
  CHECK(r.fp == 3);
  CHECK(r.fn == 1);
  CHECK(r.recall == Approx(2.0 / 3.0));
  CHECK(r.precision == Approx(2.0 / 5.0));
  REQUIRE(r.matches.size() == 2);
  const Match& mb = r.matches[0].object == "box" ? r.matches[0] : r.matches[1];
  const Match& mc = r.matches[0].object == "can" ? r.matches[0] : r.matches[1];
  CHECK(mb.errors.translation == Approx(0.003));
  CHECK(mb.errors.translation_axes.x() == Approx(0.003));
  CHECK(mb.errors.translation_axes.y() == Approx(0.0).margin(1e-12));
  CHECK(mb.errors.rotation_deg == Approx(0.0).margin(1e-6));
  CHECK(mc.errors.rotation_deg == Approx(0.0).margin(1e-4));
  CHECK(mc.errors.translation == Approx(0.0).margin(1e-9));
  CHECK(r.false_negatives.size() == 1);
  CHECK(r.false_negatives[0].find("mug") != std::string::npos);
  // the same can without its symmetry is 75 degrees off
  EvalParams no_sym;
  no_sym.symmetry = false;
  const EvalResult r2 = evaluate({g}, {d}, no_sym);
  CHECK(r2.tp == 1);
  CHECK(r2.fn == 2);
  // the thresholds: 30 degrees is a true positive under a 35-degree threshold
  EvalParams wide;
  wide.max_rotation_deg = 35;
  CHECK(evaluate({g}, {d}, wide).tp == 3);
}

TEST_CASE("evaluate: a false positive says whether it repeats a match or lies elsewhere", "[evaluate]") {
  const GtObject box = gt("box", pose(10, {0.1, 0.0, 0.9}));
  GtScene g{"s0", {box}};
  DetScene d{"s0", {}};
  Eigen::Matrix4d near = box.T_scene_model, far = box.T_scene_model;
  near(0, 3) += 0.001;
  far(1, 3) += 0.2;  // 20 cm away: clutter taken for a box
  d.detections = {{"box", box.T_scene_model, 0.9}, {"box", near, 0.8}, {"box", far, 0.7}, {"cup", far, 0.6}};
  const EvalResult r = evaluate({g}, {d});
  CHECK(r.tp == 1);
  REQUIRE(r.fp == 3);
  REQUIRE(r.false_positives.size() == 3);
  CHECK(r.false_positives[0] == "s0: box (a second detection of an instance already matched)");
  CHECK(r.false_positives[1] == "s0: box (off every instance: the nearest, already matched, by 200.0 mm / 0.0 deg)");
  CHECK(r.false_positives[2] == "s0: cup (no such object in the scene)");
}

TEST_CASE("evaluate: per-axis rotation errors, n-fold symmetry, scenes without detections", "[evaluate]") {
  GtObject box = gt("box", Eigen::Matrix4d::Identity());
  box.symmetry_order = 2;
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(4 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  PoseErrors e = pose_errors(T, box);
  CHECK(e.rotation_deg == Approx(4.0));
  CHECK(e.rotation_axes.y() == Approx(4.0));
  CHECK(e.rotation_axes.x() == Approx(0.0).margin(1e-9));
  // a half turn of a 2-fold box is no error; a quarter turn is 90 degrees
  const Eigen::Matrix4d half = turn_about_model_z(Eigen::Matrix4d::Identity(), 180, {0, 0, 0});
  CHECK(pose_errors(half, box).rotation_deg == Approx(0.0).margin(1e-6));
  CHECK(pose_errors(turn_about_model_z(Eigen::Matrix4d::Identity(), 90, {0, 0, 0}), box).rotation_deg == Approx(90.0));
  CHECK(pose_errors(half, box, false).rotation_deg == Approx(180.0));
  // a ground-truth scene without detections: all its instances are misses; low-visibility ones don't count
  GtScene g{"s1", {box, box}};
  g.objects[1].visible_fraction = 0.1;
  EvalParams p;
  p.min_visible = 0.2;
  const EvalResult r = evaluate({g}, {}, p);
  CHECK(r.fn == 1);
  CHECK(r.ignored == 1);
  CHECK(r.unmatched_scenes.size() == 1);
}

TEST_CASE("evaluate: ADD and ADD-S from the mesh, files read and refused", "[evaluate]") {
  const fs::path dir = c2f::test::scratch("evaluate");
  fs::create_directories(dir / "meshes");
  c2f::synth::save_ply(c2f::synth::make_can("can", 0.03f, 0.1f, 1), (dir / "meshes" / "can.ply").string());
  {
    std::ofstream o(dir / "scene_0.json");
    o << R"({"scene": "scene_0.pcd", "units": "m", "objects": [{"object": "can", "T_scene_model": [1,0,0,0, 0,1,0,0, 0,0,1,1, 0,0,0,1],
         "symmetry": {"order": -1, "centre": [0,0,0]}, "mesh": "meshes/can.ply"}]})";
  }
  {
    std::ofstream o(dir / "det_0.json");
    o << R"({"scene": "scene_0.pcd", "detections": [{"object": "can", "T_scene_model": [0,-1,0,0, 1,0,0,0, 0,0,1,1.002, 0,0,0,1], "score": 0.9}]})";
  }
  const GtScene g = load_ground_truth((dir / "scene_0.json").string());
  const DetScene d = load_detections((dir / "det_0.json").string());
  CHECK(g.scene == "scene_0");
  CHECK(d.scene == "scene_0");
  REQUIRE(!g.objects[0].mesh.empty());
  const EvalResult r = evaluate({g}, {d});
  REQUIRE(r.tp == 1);
  const PoseErrors& e = r.matches[0].errors;
  CHECK(e.translation == Approx(0.002));
  CHECK(e.rotation_deg == Approx(0.0).margin(1e-4));  // a quarter turn of a can
  CHECK(e.adds < 0.0035);                             // 2 mm lift plus the sampling of the surface
  CHECK(e.add > 0.02);                                // ADD counts the quarter turn
  const std::string text = report_text(r, EvalParams{});
  CHECK(text.find("TP") != std::string::npos);
  CHECK(report_json(r, EvalParams{}).find("\"recall\": 1.0") != std::string::npos);
  {
    std::ofstream o(dir / "bad.json");
    o << R"({"scene": "x.pcd", "objects": [{"object": "can", "T_scene_model": [1,0,0,0, 0,2,0,0, 0,0,1,0, 0,0,0,1]}]})";
  }
  CHECK_THROWS_WITH(load_ground_truth((dir / "bad.json").string()), Catch::Contains("not a rigid transform"));
  {
    std::ofstream o(dir / "broken.json");
    o << R"({"scene": "x.pcd", "objects": [)";
  }
  CHECK_THROWS_WITH(load_ground_truth((dir / "broken.json").string()), Catch::Contains("not valid JSON"));
  CHECK_THROWS_WITH(load_detections((dir / "scene_0.json").string()), Catch::Contains("no \"detections\""));
  CHECK_THROWS_WITH(json_files((dir / "missing").string(), "--gt"), Catch::Contains("no such file"));
}

TEST_CASE("evaluate: malformed symmetry, counts and meshes in the ground truth are refused by name",
          "[evaluate][untrusted]") {
  using Catch::Contains;
  const std::string bad = std::string(C2F_SOURCE_DIR) + "/tests/data/bad/";
  // "centre":[] and [0.0] were read past their end; an order of 2e9 took minutes
  CHECK_THROWS_WITH(load_ground_truth(bad + "gt_centre_empty.json"),
                    Contains("symmetry centre of 'a' must be 3 numbers"));
  CHECK_THROWS_WITH(load_ground_truth(bad + "gt_centre_short.json"),
                    Contains("symmetry centre of 'a' must be 3 numbers"));
  CHECK_THROWS_WITH(load_ground_truth(bad + "gt_order_huge.json"), Contains("got 2000000000"));
  // a string where a number belongs: the JSON library's type error, naming the file
  const fs::path dir = c2f::test::scratch("evaluate_bad");
  fs::create_directories(dir);
  std::ofstream(dir / "typed.json") << R"({"objects":[{"object":"a","T_scene_model":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],)"
                                    << R"("visible_fraction":"most"}]})";
  CHECK_THROWS_WITH(load_ground_truth((dir / "typed.json").string()), Contains("typed.json") && Contains("type"));
  std::ofstream(dir / "score.json")
      << R"({"detections":[{"object":"a","T_scene_model":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],)"
      << R"("score":[1]}]})";
  CHECK_THROWS_WITH(load_detections((dir / "score.json").string()), Contains("score.json"));
  fs::remove_all(dir);
  // PLY meshes whose counts are not numbers, or more than the file holds (a hang, or 3.2 GB)
  CHECK_THROWS_WITH(c2f::synth::load_ply(bad + "vertex_1e11/a.ply", "a"), Contains("'1e11' is not a whole number"));
  CHECK_THROWS_WITH(c2f::synth::load_ply(bad + "junk_1e18/a.ply", "a"), Contains("is over the limit"));
}
