// BOP data sets: the layout's files (c2f/bop/dataset.hpp) on ../shared/data/ycbv_bop, the results CSV, and
// the pose-error functions of the benchmark (c2f/bop/metrics.hpp) against values worked out by hand.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "c2f/bop/dataset.hpp"
#include "c2f/bop/metrics.hpp"
#include "c2f/core/pose.hpp"
#ifdef C2F_TEST_BOP_OPENCV
#include "c2f/opencv/bop.hpp"
#endif
#include "test_helpers.hpp"

namespace fs = std::filesystem;
using namespace c2f;

namespace {
std::string ycbv_dir() {
  for (const char* d : {"../shared/data/ycbv_bop", "../../shared/data/ycbv_bop"})
    if (fs::exists(fs::path(C2F_SOURCE_DIR) / d)) return (fs::path(C2F_SOURCE_DIR) / d).lexically_normal().string();
  return "";
}
using test::scratch;
void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }
}  // namespace

TEST_CASE("BOP: the YCB-Video frame's models_info, scene_gt and scene_camera as the files say", "[bop]") {
  const std::string dir = ycbv_dir();
  if (dir.empty()) {
    WARN("skipped: ../shared/data/ycbv_bop (beside the checkout) is absent");
    return;
  }
  CHECK(bop::is_models_dir(dir + "/models"));
  const auto info = bop::read_models_info(dir + "/models/models_info.json");
  REQUIRE(info.size() == 21);
  CHECK(info.at(8).name == "obj_000008");
  CHECK(info.at(8).label == "009_gelatin_box");
  CHECK(info.at(8).diameter == Approx(0.1130460892689349));
  CHECK(info.at(8).size.x() == Approx(0.088946));
  const auto scenes = bop::scene_dirs(dir + "/test");
  REQUIRE(scenes.size() == 1);
  CHECK(bop::scene_id(scenes[0]) == 1);
  CHECK(bop::scene_dirs(scenes[0]) == scenes);  // one scene given directly
  const auto gt = bop::read_scene_gt(scenes[0] + "/scene_gt.json");
  REQUIRE(gt.at(1).size() == 3);
  CHECK(gt.at(1)[0].obj_id == 8);
  CHECK(gt.at(1)[1].obj_id == 14);
  CHECK(gt.at(1)[2].obj_id == 21);
  CHECK(gt.at(1)[0].T_scene_model(2, 3) == Approx(0.5926409962060181));   // mm -> m
  CHECK(gt.at(1)[0].T_scene_model(0, 1) == Approx(-0.6309259097300829));  // row-major R
  const auto cams = bop::read_scene_camera(scenes[0] + "/scene_camera.json");
  CHECK(cams.at(1).fx == Approx(1066.778));
  CHECK(cams.at(1).cy == Approx(241.3109));
  CHECK(cams.at(1).depth_scale == Approx(0.1));
  CHECK(bop::image_file(scenes[0], "rgb", 1).size() > 0);
  CHECK(bop::image_file(scenes[0], "rgb", 2).empty());
#ifdef C2F_TEST_BOP_OPENCV
  const opencv::RgbdFrame f = opencv::read_bop_image(scenes[0], 1);
  CHECK(f.depth.cols == 640);
  CHECK(f.depth.rows == 480);
  CHECK(f.depth_scale == Approx(10000.0));  // units per metre: value x 0.1 = mm
  CHECK(f.intrinsics.fx == Approx(1066.778));
  CHECK(opencv::bop_image_ids(scenes[0]) == std::vector<int>{1});
  // the gelatin box's centre projects onto depth about its distance (its front face is nearer)
  const Eigen::Vector3d c = gt.at(1)[0].T_scene_model.topRightCorner<3, 1>();
  const float z = opencv::depth_at(f, int(std::lround(f.intrinsics.fx * c.x() / c.z() + f.intrinsics.cx)),
                                   int(std::lround(f.intrinsics.fy * c.y() / c.z() + f.intrinsics.cy)));
  CHECK(z > c.z() - 0.06);
  CHECK(z < c.z() + 0.01);
#endif
}

TEST_CASE("BOP: malformed files are refused with the file and the field named", "[bop]") {
  const fs::path bad = scratch("scene_gt.json");
  write(bad, R"({"1": [{"obj_id": 3, "cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0], "cam_t_m2c": [0, 0, 500]}]})");
  CHECK_THROWS_WITH(bop::read_scene_gt(bad.string()), Catch::Contains("cam_R_m2c") && Catch::Contains("9 numbers"));
  write(bad, R"({"1": [{"obj_id": 3, "cam_R_m2c": [2, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]}]})");
  CHECK_THROWS_WITH(bop::read_scene_gt(bad.string()), Catch::Contains("not orthonormal"));
  write(bad, "{not json");
  CHECK_THROWS_WITH(bop::read_scene_gt(bad.string()), Catch::Contains("not valid JSON"));
  const fs::path info = scratch("models_info.json");
  write(info, R"({"5": {"diameter": -3}})");
  CHECK_THROWS_WITH(bop::read_models_info(info.string()), Catch::Contains("positive 'diameter'"));
  write(info, R"({"x5": {"diameter": 3}})");
  CHECK_THROWS_WITH(bop::read_models_info(info.string()), Catch::Contains("not an image id"));
  const fs::path cam = scratch("scene_camera.json");
  write(cam, R"({"1": {"cam_K": [0, 0, 320, 0, 500, 240, 0, 0, 1], "depth_scale": 1}})");
  CHECK_THROWS_WITH(bop::read_scene_camera(cam.string()), Catch::Contains("focal lengths"));
  CHECK_THROWS_AS(bop::read_scene_gt((scratch("") / "missing.json").string()), c2f::invalid_argument);
}

TEST_CASE("BOP results CSV: written in the format, read back, malformed lines named", "[bop]") {
  std::vector<bop::Result> rows(2);
  rows[0].scene_id = 48, rows[0].im_id = 1, rows[0].obj_id = 14, rows[0].score = 0.75, rows[0].time = 1.5;
  rows[0].T_scene_model =
      make_pose(Eigen::Vector3f(1, 2, 3), 0.7f, Eigen::Vector3f(0.01f, -0.02f, 0.6f)).cast<double>();
  rows[1] = rows[0];
  rows[1].obj_id = 8;
  const fs::path f = scratch("results.csv");
  bop::write_results_csv(f.string(), rows);
  CHECK(!fs::exists(f.string() + ".tmp"));
  std::ifstream in(f);
  std::string header, line;
  std::getline(in, header);
  std::getline(in, line);
  CHECK(header == "scene_id,im_id,obj_id,score,R,t,time");
  CHECK(line.rfind("48,1,14,0.75,", 0) == 0);
  const std::vector<bop::Result> back = bop::read_results_csv(f.string());
  REQUIRE(back.size() == 2);
  CHECK(back[1].obj_id == 8);
  CHECK(back[0].time == Approx(1.5));
  CHECK((back[0].T_scene_model - rows[0].T_scene_model).cwiseAbs().maxCoeff() < 1e-7);
  write(f, "scene_id,im_id,obj_id,score,R,t,time\n1,1,2,0.5,1 0 0 0 1 0 0 0 1,0 0 nan,1\n");
  CHECK_THROWS_WITH(bop::read_results_csv(f.string()), Catch::Contains("line 2") && Catch::Contains("'t'"));
  write(f, "1,1,2,0.5,1 0 0 0 1 0 0 0 1\n");
  CHECK_THROWS_WITH(bop::read_results_csv(f.string()), Catch::Contains("7 comma-separated"));
  // ids an int cannot hold, negative or not whole (2e58 converted to int was undefined behaviour: a fuzzer's find)
  write(f, "1,2222222222222222222222222222222222222222222222222222222222,1,0.9,1 0 0 0 1 0 0 0 1,10 20 800,1.5\n");
  CHECK_THROWS_WITH(bop::read_results_csv(f.string()), Catch::Contains("'im_id' must be a whole number"));
  write(f, "1,1,-3,0.9,1 0 0 0 1 0 0 0 1,10 20 800,1.5\n");
  CHECK_THROWS_WITH(bop::read_results_csv(f.string()), Catch::Contains("'obj_id' must be a whole number"));
  write(f, "1.5,1,3,0.9,1 0 0 0 1 0 0 0 1,10 20 800,1.5\n");
  CHECK_THROWS_WITH(bop::read_results_csv(f.string()), Catch::Contains("'scene_id' must be a whole number"));
  CHECK(bop::object_name(8) == "obj_000008");
  CHECK(bop::object_id("obj_000021") == 21);
  CHECK(bop::object_id("000021") == 21);
  CHECK(!bop::object_id("mug").has_value());
}

TEST_CASE("BOP pose errors: MSSD, MSPD, ADD and ADI against hand-worked values, symmetries", "[bop][metrics]") {
  // a 10 x 6 x 2 cm box's corners
  Eigen::Matrix3Xd P(3, 8);
  for (int i = 0; i < 8; ++i)
    P.col(i) = Eigen::Vector3d(i & 1 ? 0.05 : -0.05, i & 2 ? 0.03 : -0.03, i & 4 ? 0.01 : -0.01);
  Eigen::Matrix4d Tg = Eigen::Matrix4d::Identity();
  Tg(2, 3) = 0.5;
  const std::vector<Eigen::Matrix4d> none{Eigen::Matrix4d::Identity()};
  CHECK(bop::mssd(Tg, Tg, P, none) == Approx(0.0).margin(1e-12));
  Eigen::Matrix4d Te = Tg;
  Te(0, 3) += 0.01;  // 1 cm along x
  CHECK(bop::mssd(Te, Tg, P, none) == Approx(0.01));
  CHECK(bop::add(Te, Tg, P) == Approx(0.01));
  CHECK(bop::adi(Te, Tg, P) <= 0.01 + 1e-9);
  Eigen::Matrix3d K;
  K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  CHECK(bop::mspd(Te, Tg, K, P, none) == Approx(500 * 0.01 / 0.49));  // the nearest corners move most
  // turned half about z: the box maps onto itself, which its symmetry says
  Eigen::Matrix4d Rz = Eigen::Matrix4d::Identity();
  Rz.topLeftCorner<3, 3>() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Matrix4d Tf = Tg * Rz;
  CHECK(bop::mssd(Tf, Tg, P, none) == Approx(2 * std::sqrt(0.05 * 0.05 + 0.03 * 0.03)));
  const auto syms = bop::symmetry_transformations({Rz}, {}, {});
  REQUIRE(syms.size() == 2);
  CHECK(bop::mssd(Tf, Tg, P, syms) == Approx(0.0).margin(1e-9));
  CHECK(bop::adi(Tf, Tg, P) == Approx(0.0).margin(1e-7));
  // a continuous symmetry about z through (0, 0, 0.01): ceil(pi / 0.01) steps, each combined with the discrete
  const auto cont = bop::symmetry_transformations({Rz}, {Eigen::Vector3d::UnitZ()}, {Eigen::Vector3d(0, 0, 0.01)});
  CHECK(cont.size() == 2 * 315);
  for (const auto& T : cont)
    CHECK(
        (T.topLeftCorner<3, 3>() * Eigen::Vector3d(0, 0, 0.01) + T.topRightCorner<3, 1>() - Eigen::Vector3d(0, 0, 0.01))
            .norm() < 1e-12);
  // greedy matching: estimates in score order, each to the free instance of lowest error below the threshold
  CHECK(bop::matched_instances({{0.02, 0.01}, {0.03, 0.5}}, 2, 0.04) == 2);
  CHECK(bop::matched_instances({{0.02, 0.01}, {0.5, 0.03}}, 2, 0.04) == 1);  // both want instance 1
  CHECK(bop::matched_instances({{0.02, 0.01}, {0.5, 0.03}}, 2, 0.025) == 1);
  CHECK(bop::recall_thresholds().size() == 10);
}
