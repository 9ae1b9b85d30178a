// The PCL adapter and the tool's workflow on real data: the milk carton in a cluttered Kinect scene,
// segmentation against the mOSD ground truth, and refusal of bad input. Tests that need
// ../shared/data skip (with a message) when it is absent.
#include <pcl/common/io.h>
#include <pcl/features/integral_image_normal.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <random>

#include "c2f/bop/dataset.hpp"
#include "c2f/c2f.hpp"
#include "c2f/pcl/cloud.hpp"
#include "c2f/pcl/features.hpp"
#include "c2f/pcl/grid_search.hpp"
#include "c2f/pcl/io.hpp"
#include "c2f/pcl/scene_cloud.hpp"
#include "c2f/pcl/segmentation.hpp"
#include "c2f/pcl/workflow.hpp"
#include "common/evaluate.hpp"
#include "common/synth.hpp"
#ifdef C2F_TEST_OPENCV
#include "c2f/opencv/model_building.hpp"
#include "common/model_files.hpp"
#include "rendered_frames.hpp"
#endif
#include "test_helpers.hpp"

namespace fs = std::filesystem;
using namespace c2f;

using test::kSanitized;  // the longest end-to-end tests recognise fewer scene views under ASan

namespace {
// PCL's console quiet, as in the tool: it warns about every NaN point and every keypoint without a frame, which
// would bury a failing test's report
[[maybe_unused]] const bool pcl_quiet = (workflow::quiet_pcl_console(), true);

std::string data_dir() {
  for (const char* d : {"../shared/data", "../../shared/data", "../../../shared/data"})
    if (fs::exists(fs::path(C2F_SOURCE_DIR) / d)) return (fs::path(C2F_SOURCE_DIR) / d).lexically_normal().string();
  return "";
}
#define REQUIRE_DATA(dir)                                                                       \
  const std::string dir = data_dir();                                                           \
  if (dir.empty()) {                                                                            \
    WARN("skipped: ../shared/data (beside the checkout) is absent; this test needs real data"); \
    return;                                                                                     \
  }
using test::scratch;
// a box, a can and a bottle, each in every one of `scenes` scenes seen from 2 viewpoints; 18 training views
synth::SynthParams small_rendered_set(const fs::path& dir, std::size_t scenes) {
  synth::SynthParams p;
  p.objects = 3;
  p.scenes = scenes;
  p.views_per_scene = 2;
  p.training_views = 18;
  p.min_per_scene = p.max_per_scene = 3;
  synth::write_dataset(dir.string(), p);
  return p;
}
Eigen::Matrix4f read_pose(const std::string& file) {
  std::ifstream f(file);
  Eigen::Matrix4f T;
  for (int i = 0; i < 16; ++i) f >> T(i / 4, i % 4);
  REQUIRE(f);
  return T;
}
}  // namespace

TEST_CASE("c2f finds exactly one milk carton in the real Kinect scene, within 1 cm and 5 degrees", "[pcl][milk]") {
  REQUIRE_DATA(data);
  const std::string milk = data + "/milk/";
  const TrainedModels models = workflow::train({milk + "milk_model.pcd"}, workflow::FeatureSettings{});
  REQUIRE(models.objects.size() == 1);
  CHECK(models.objects[0].name == "milk_model");
  const std::string db = scratch("milk.c2f").string();
  save_trained_models(db, models);
  const workflow::SceneRecognizer rec(db);
  const workflow::Scene scene = workflow::Scene::load(milk + "milk_scene.pcd");
  const workflow::SceneResult r = rec.recognize(scene);
  const Eigen::Matrix4f truth = read_pose(milk + "milk_reference_pose.txt");
  REQUIRE(r.detections.size() == 1);
  const Detection& d = r.detections[0];
  const PoseError e = pose_error(d.T_scene_model, truth);
  INFO("error " << e.translation * 1000 << " mm, " << e.rotation * 180 / M_PI << " deg, score " << d.score);
  CHECK(d.name == "milk_model");
  CHECK(e.translation < 0.01);
  CHECK(e.rotation * 180 / M_PI < 5.0);
  CHECK(d.score > 0.5);
  CHECK(r.num_segments > 1);
  CHECK(scene.width() == 640);
  CHECK(scene.height() == 480);
  CHECK(r.labels.size() == scene.size());
  CHECK(scene.labels().empty());  // the milk scene has no label field
  const std::string png = scratch("overlay.png").string();
  rec.write_overlay(scene, r, png);
  CHECK(fs::file_size(png) > 10000);
  // an index of the user's own through IndexFactory: used for the merged index, the same detection
  std::size_t built = 0;
  const workflow::SceneRecognizer mine(models, workflow::scene_recognizer_defaults(), [&](DescriptorView rows) {
    ++built;
    return AnyIndex(KdTreeIndex(rows), "kdtree");
  });
  CHECK(built == 1);
  CHECK(mine.recognizer().database().index().name() == "kdtree");
  const workflow::SceneResult r2 = mine.recognize(scene);
  REQUIRE(r2.detections.size() == 1);
  CHECK(r2.detections[0].T_scene_model.isApprox(d.T_scene_model, 1e-4f));
}

TEST_CASE("segmentation of the mOSD learn scenes matches most objects with IoU >= 0.5", "[pcl][segmentation]") {
  REQUIRE_DATA(data);
  workflow::SegmentationScore total;
  std::size_t scenes = 0;
  for (const auto& e : fs::directory_iterator(data + "/mosd_learn")) {
    if (e.path().extension() != ".pcd") continue;
    const workflow::Scene scene = workflow::Scene::load(e.path().string());
    REQUIRE(scene.labels().size() == scene.size());
    const workflow::SceneResult r = workflow::segment(scene);
    const auto s = workflow::score_segmentation(scene.labels(), r.labels);
    total.objects += s.objects, total.matched += s.matched, total.over += s.over, total.under += s.under;
    ++scenes;
  }
  const double share = double(total.matched) / double(total.objects);
  WARN("mOSD learn: " << scenes << " scenes, " << total.objects << " objects, matched " << total.matched << " ("
                      << 100 * share << "%), over-segmented " << total.over << ", under-segmenting " << total.under);
  CHECK(scenes == 20);
  CHECK(share >= 0.75);  // measured 80.6% (54 of 67); the cylinder scenes are the hard ones
}

TEST_CASE("small segments merge into their largest neighbour, in the order of the supervoxel labels",
          "[pcl][segmentation]") {
  using Map = std::map<std::uint32_t, std::uint32_t>;
  using Adjacency = std::multimap<std::uint32_t, std::uint32_t>;
  // segments named 70, 10, 55, 3 in the input: numbered 1..4 by their smallest supervoxel
  Map seg{{1, 70}, {2, 70}, {3, 70}, {4, 70}, {5, 70}, {6, 10}, {7, 10}, {8, 55}, {9, 55}, {10, 55}, {11, 55}, {12, 3}};
  const Adjacency adj{{1, 2}, {2, 3}, {3, 4}, {4, 5}, {5, 6}, {6, 7}, {7, 8}, {8, 9}, {9, 10}, {10, 11}, {40, 1}};
  SECTION("a small segment joins its neighbour of most supervoxels; one without neighbours stays") {
    const Map m = pcl_adapter::merge_small_segments(seg, adj, 3);
    CHECK(m == Map{{1, 1}, {2, 1}, {3, 1}, {4, 1}, {5, 1}, {6, 1}, {7, 1}, {8, 3}, {9, 3}, {10, 3}, {11, 3}, {12, 4}});
  }
  SECTION("a segment of more than max_small supervoxels stays") {
    const Map m = pcl_adapter::merge_small_segments(seg, adj, 1);
    CHECK(m == Map{{1, 1}, {2, 1}, {3, 1}, {4, 1}, {5, 1}, {6, 2}, {7, 2}, {8, 3}, {9, 3}, {10, 3}, {11, 3}, {12, 4}});
  }
  SECTION("between neighbours of the same size, the higher number") {
    seg[5] = 10;  // 1..4 | 5 6 7 | 8..11: the small one between two of 4
    const Map m = pcl_adapter::merge_small_segments(seg, adj, 3);
    CHECK(m.at(4) == 1);
    CHECK(m.at(5) == 3);
    CHECK(m.at(6) == 3);
    CHECK(m.at(7) == 3);
    CHECK(m.at(8) == 3);
  }
  SECTION("a chain of small segments ends in the large one") {
    // 1 | 2 3 | 4 5 6 7: the single one joins the pair, the pair (now 3) joins the four
    const Map chain{{1, 1}, {2, 2}, {3, 2}, {4, 3}, {5, 3}, {6, 3}, {7, 3}};
    const Map m = pcl_adapter::merge_small_segments(chain, Adjacency{{1, 2}, {3, 4}, {4, 5}, {5, 6}, {6, 7}}, 3);
    for (const auto& [sv, s] : m) CHECK(s == 3);
  }
  SECTION("PCL's rules: sizes as the pass finds them, one supervoxel at a time") {
    // 4 - 1 - 2 - 3, four segments of one supervoxel. Supervoxel 1 joins 4 (the higher number of two equals);
    // then 2 sees 1 still at its old size (lists are erased when the pass ends) and 3 alike: it joins 3. At
    // max_small 1 the two pairs stay; a merge that updated segments at once would end with one segment.
    const Map single{{1, 1}, {2, 2}, {3, 3}, {4, 4}};
    const Adjacency path{{1, 2}, {1, 4}, {2, 3}};
    CHECK(pcl_adapter::merge_small_segments(single, path, 1) == Map{{1, 4}, {2, 3}, {3, 3}, {4, 4}});
    // at max_small 2 the pairs are small too: {4, 1} joins {3, 2} in the next pass
    CHECK(pcl_adapter::merge_small_segments(single, path, 2) == Map{{1, 3}, {2, 3}, {3, 3}, {4, 3}});
  }
}

namespace {
// Blocks of the sizes a small graph's nodes take, half of them kept and half freed in a shuffled order: the
// allocations after it come from scattered addresses.
std::vector<std::unique_ptr<char[]>> scattered_heap(unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<std::unique_ptr<char[]>> blocks, kept;
  for (int i = 0; i < 20000; ++i) blocks.emplace_back(new char[16 + rng() % 112]);
  std::shuffle(blocks.begin(), blocks.end(), rng);
  for (std::size_t i = 0; i < blocks.size(); i += 2) kept.push_back(std::move(blocks[i]));
  return kept;
}
}  // namespace

TEST_CASE("segmentation gives the same segments on every call in one process, wherever the heap puts its nodes",
          "[pcl][segmentation]") {
  REQUIRE_DATA(data);
  // scenes where PCL's own merge of small segments (the order of its graph's nodes in memory) gave other
  // segments after scattered_heap in 4 of 4 tries. Under ASan its allocator's quarantine does not hand the
  // freed blocks out again, so there the test cannot tell the two merges apart; the release build can.
  for (const char* name : {"learn33.pcd", "learn35.pcd"}) {
    const workflow::Scene scene = workflow::Scene::load(data + "/mosd_learn/" + name);
    const std::vector<std::uint32_t> first = workflow::segment(scene).labels;
    for (unsigned seed = 1; seed <= 2; ++seed) {
      const auto kept = scattered_heap(seed);
      INFO(name << ", heap scattered with seed " << seed);
      CHECK(workflow::segment(scene).labels == first);
    }
  }
}

TEST_CASE("segmentation scoring counts matches, over- and under-segmentation", "[pcl][segmentation]") {
  // objects 20 and 30 (6 points each) on a table (label 1)
  const std::vector<std::uint32_t> truth{1, 1, 20, 20, 20, 20, 20, 20, 30, 30, 30, 30, 30, 30};
  const auto perfect = workflow::score_segmentation(truth, {0, 0, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2});
  CHECK(perfect.objects == 2);
  CHECK(perfect.matched == 2);
  CHECK(perfect.over == 0);
  CHECK(perfect.under == 0);
  const auto merged = workflow::score_segmentation(truth, {0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1});
  CHECK(merged.matched == 0);  // IoU 6/13 each
  CHECK(merged.under == 1);
  const auto split = workflow::score_segmentation(truth, {0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4, 4, 4, 4});
  CHECK(split.matched == 1);  // object 30 only; object 20 is in three pieces of IoU 1/3
  CHECK(split.over == 1);
}

TEST_CASE("PCL clouds: NaN points are skipped, traits read points and normals", "[pcl]") {
  pcl::PointCloud<pcl::PointNormal> c;
  c.resize(3);
  c[0].x = 1, c[0].y = 2, c[0].z = 3, c[0].normal_z = 1;
  c[1].x = std::numeric_limits<float>::quiet_NaN();
  c[2].x = 4, c[2].y = 5, c[2].z = 6;
  static_assert(traits::has_normals_v<pcl::PointCloud<pcl::PointNormal>>);
  static_assert(!traits::has_normals_v<pcl::PointCloud<pcl::PointXYZ>>);
  CHECK(traits::size(c) == 3);
  CHECK(traits::normal(c, 0).z() == 1.0f);
  const auto f = pcl_adapter::finite_points(c);
  CHECK(f.points.cols() == 2);
  CHECK(f.index == std::vector<std::size_t>{0, 2});
  pcl::PointCloud<pcl::PointXYZ> nan(5, 1);
  for (auto& p : nan) p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(pcl_adapter::finite_points(nan), Catch::Contains("no finite point"));
}

TEST_CASE("bad input is refused with a clear message", "[pcl][errors]") {
  CHECK_THROWS_WITH(pcl_adapter::load_cloud<pcl::PointXYZ>("/nonexistent/x.pcd"), Catch::Contains("no such file"));
  const std::string txt = scratch("notes.txt").string();
  std::ofstream(txt) << "hello";
  CHECK_THROWS_WITH(pcl_adapter::load_cloud<pcl::PointXYZ>(txt), Catch::Contains(".pcd or .ply"));
  // a PCD with only NaNs, and a model with fewer points than a descriptor needs
  pcl::PointCloud<pcl::PointXYZRGBA> nan(10, 1);
  for (auto& p : nan) p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
  const std::string nan_file = scratch("nan.pcd").string();
  pcl::io::savePCDFileASCII(nan_file, nan);
  CHECK_THROWS_WITH(workflow::train({nan_file}, {}), Catch::Contains("no finite point"));
  pcl::PointCloud<pcl::PointXYZRGBA> tiny;
  for (int i = 0; i < 5; ++i) {
    pcl::PointXYZRGBA p;
    p.x = 0.001f * float(i), p.y = 0.f, p.z = 1.f;
    tiny.push_back(p);
  }
  const std::string tiny_file = scratch("tiny.pcd").string();
  pcl::io::savePCDFileASCII(tiny_file, tiny);
  CHECK_THROWS_AS(workflow::train({tiny_file}, {}), c2f::invalid_argument);
  // a PCD header with no points
  const std::string empty = scratch("empty.pcd").string();
  std::ofstream(empty)
      << "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
         "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n";
  CHECK_THROWS_AS(pcl_adapter::load_cloud<pcl::PointXYZ>(empty), c2f::invalid_argument);
}

namespace {
/// The message of the c2f::invalid_argument that loading `file` gives (empty when it loads).
std::string load_error(const std::string& file) {
  try {
    pcl_adapter::load_blob(file).to_cloud<pcl::PointXYZRGBA>();
  } catch (const c2f::invalid_argument& e) {
    return e.what();
  }
  return {};
}
std::string write_file(const std::string& name, const std::string& bytes) {
  const std::string f = scratch(name).string();
  std::ofstream(f, std::ios::binary) << bytes;
  return f;
}
}  // namespace

TEST_CASE("untrusted cloud files: each bad kind is a clear error naming the file, before PCL's reader sees it",
          "[pcl][errors][untrusted]") {
  using Catch::Contains;
  // 0 bytes, text, random bytes: PCL's reader crashed on these (SIGSEGV)
  CHECK_THAT(load_error(write_file("zero.pcd", "")), Contains("zero.pcd") && Contains("not a PCD file"));
  CHECK_THAT(load_error(write_file("text.pcd", "Hello, this is a text file\nnot a cloud\n")),
             Contains("text.pcd") && Contains("not a PCD file"));
  std::string random(4096, '\0');
  std::mt19937 rng(7);
  for (char& c : random) c = char(rng() & 0xff);
  CHECK_THAT(load_error(write_file("random.pcd", random)), Contains("random.pcd"));
  CHECK_THAT(load_error(write_file("random.ply", "ply\n" + random)), Contains("random.ply"));
  // a PLY of 86 bytes whose vertices hold a list (PCL's PLY reader asserted)
  const std::string list_ply =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\nend_header\n1 0.5\n";
  CHECK_THAT(load_error(write_file("list.ply", list_ply)), Contains("list property 'x' in element 'vertex'"));
  // fields PCL would map silently wrong: x as one byte (reads past the point, or zeros)
  const std::string head =
      "VERSION 0.7\nFIELDS x y z\nSIZE 1 4 4\nTYPE U F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n";
  CHECK_THAT(load_error(write_file("byte_x.pcd", head + "DATA ascii\n1 2 3\n")), Contains("'x' must be one 4-byte"));
  // memory bombs from small files: a billion points, COUNT 10^9, 4 GB compressed
  const std::string billion =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1000000000\nHEIGHT 1\nDATA binary\n";
  CHECK_THAT(load_error(write_file("billion.pcd", billion + std::string(100, '\0'))), Contains("over the limit"));
  const std::string count =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1000000000\nWIDTH 1\nDATA ascii\n1 2 3\n";
  CHECK_THAT(load_error(write_file("count.pcd", count)), Contains("COUNT"));
  std::string bomb = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 333333333\nDATA binary_compressed\n";
  const std::uint32_t sizes[2] = {2000, 3999999996u};
  bomb += std::string(reinterpret_cast<const char*>(sizes), 8) + std::string(2000, '\0');
  CHECK_THAT(load_error(write_file("bomb.pcd", bomb)), Contains("over the limit"));
  CHECK_THAT(
      load_error(write_file("minus.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH -5\nDATA ascii\n")),
      Contains("'-5' is not a whole number"));
  // a point at 1e30 (PCL's octree asserted on it in segmentation)
  pcl::PointCloud<pcl::PointXYZRGBA> far(100, 1);
  for (std::size_t i = 0; i < far.size(); ++i) far[i].x = 0.01f * float(i), far[i].y = 0, far[i].z = 1;
  far[42].x = 1e30f;
  const std::string far_file = scratch("far.pcd").string();
  pcl::io::savePCDFileBinary(far_file, far);
  CHECK_THAT(load_error(far_file), Contains("point 42") && Contains("beyond"));
  CHECK_THROWS_WITH(pcl_adapter::finite_points(far), Contains("point 42"));
  // and a good file still loads, binary_compressed included
  far[42].x = 0.5f;
  pcl::io::savePCDFileBinaryCompressed(far_file, far);
  CHECK(load_error(far_file).empty());
}

TEST_CASE("radii out of proportion are refused with what they would cost", "[pcl][errors][untrusted]") {
  using Catch::Contains;
  // a keypoint radius far below the spacing: every point a keypoint, 1344 floats each
  pcl::PointCloud<pcl::PointXYZRGBA> plane(300, 300);
  for (std::size_t v = 0; v < 300; ++v)
    for (std::size_t u = 0; u < 300; ++u) {
      auto& p = plane(u, v);
      p.z = 1.0f, p.x = (float(u) - 150.0f) / 525.0f, p.y = (float(v) - 150.0f) / 525.0f;
      p.r = p.g = p.b = std::uint8_t(u + v);
    }
  const std::string file = scratch("plane.pcd").string();
  pcl::io::savePCDFileBinary(file, plane);
  workflow::FeatureSettings fs_;
  fs_.color = true;
  fs_.model_keypoint_radius = fs_.scene_keypoint_radius = 1e-9f;
  fs_.shot_radius = 0.04f;
  fs_.model_views = 0;
  CHECK_THROWS_WITH(workflow::train({file}, fs_), Contains("keypoint radius of 1e-09") && Contains("MB"));
  // a database whose SHOT radius is 50 m (or 5 m) for a model some 30 cm wide
  TrainedModels m;
  TrainedObject o;
  o.name = "box";
  TrainedSurface s;
  s.keypoints.points = Eigen::Matrix3Xf::Random(3, 20) * 0.1f;
  s.keypoints.normals = Eigen::Matrix3Xf::Random(3, 20);
  s.descriptors = DescriptorMatrix::Random(20, 352);
  o.surfaces.push_back(s);
  o.dense = s.keypoints;
  m.objects.push_back(o);
  m.metadata = R"({"descriptor":"SHOT352","model_keypoint_radius":0.01,"scene_keypoint_radius":0.01,"shot_radius":50})";
  CHECK_THROWS_WITH(workflow::SceneRecognizer(m), Contains("radii must be in (0, 10] m, one is 50"));
  m.metadata = R"({"descriptor":"SHOT352","model_keypoint_radius":0.01,"scene_keypoint_radius":0.01,"shot_radius":5})";
  CHECK_THROWS_WITH(workflow::SceneRecognizer(m),
                    Contains("SHOT radius of 5 m") && Contains("largest model's diameter"));
  m.metadata =
      R"({"descriptor":"SHOT352","model_keypoint_radius":0.01,"scene_keypoint_radius":0.01,"shot_radius":0.05})";
  CHECK_NOTHROW(workflow::SceneRecognizer(m));
  // SHOT-colour rows without their shape part (PCL then writes the 992 colour values first and leaves the last 352
  // zero): scenes would never match them
  m.metadata =
      R"({"descriptor":"SHOT1344","model_keypoint_radius":0.01,"scene_keypoint_radius":0.01,"shot_radius":0.05})";
  m.objects[0].surfaces[0].descriptors = DescriptorMatrix::Random(20, 1344).cwiseAbs();
  m.objects[0].surfaces[0].descriptors.rightCols(352).setZero();
  CHECK_THROWS_WITH(workflow::SceneRecognizer(m), Contains("no shape part") && Contains("train it again"));
  const std::string db_file = (test::scratch("shape_part") / "db.c2f").string();
  fs::create_directories(fs::path(db_file).parent_path());
  save_trained_models(db_file, m);  // the same check on rows read from the mapped file
  CHECK_THROWS_WITH(workflow::SceneRecognizer(db_file), Contains("no shape part") && Contains("train it again"));
  m.objects[0].surfaces[0].descriptors.col(1343).setConstant(0.1f);
  CHECK_NOTHROW(workflow::SceneRecognizer(m));
  save_trained_models(db_file, m);
  CHECK_NOTHROW(workflow::SceneRecognizer(db_file));
}

TEST_CASE("SHOT and SHOT-colour descriptors of the milk model, NaN descriptors dropped", "[pcl][features]") {
  REQUIRE_DATA(data);
  const auto model = pcl_adapter::load_cloud<pcl::PointXYZRGBA>(data + "/milk/milk_model.pcd");
  pcl_adapter::FeatureParams p;
  p.dense_radius = -2.0f;  // in cloud resolutions: the resolution is measured
  const pcl_adapter::CloudFeatures shot = pcl_adapter::extract_features(*model, p);
  CHECK(shot.descriptors.cols() == 352);
  CHECK(shot.descriptors.allFinite());
  CHECK(shot.keypoints.size() == std::size_t(shot.descriptors.rows()));
  CHECK(shot.keypoints.size() > 300);
  CHECK(shot.resolution > 0.0005f);
  CHECK(shot.resolution < 0.005f);
  p.color = true;
  p.keypoint_radius = 0.02f;
  const pcl_adapter::CloudFeatures color = pcl_adapter::extract_features(*model, p);
  CHECK(color.descriptors.cols() == 1344);
  CHECK(color.descriptors.allFinite());
  // SHOT-colour is the shape histogram (the first 352 values) and the colour histogram (the other 992), on any
  // number of threads: every descriptor has both parts, and 0 (all cores), 1 and 2 threads give the same bits
  REQUIRE(color.descriptors.rows() > 50);
  for (Eigen::Index k = 0; k < color.descriptors.rows(); ++k) {
    CHECK(color.descriptors.row(k).head(352).cwiseAbs().sum() > 0.05f);
    CHECK(color.descriptors.row(k).tail(992).cwiseAbs().sum() > 0.05f);
  }
  for (int threads : {1, 2}) {
    pcl_adapter::FeatureParams pt = p;
    pt.num_threads = threads;
    CHECK(pcl_adapter::extract_features(*model, pt).descriptors == color.descriptors);
    pt.color = false;
    pt.keypoint_radius = 0.01f;
    CHECK(pcl_adapter::extract_features(*model, pt).descriptors == shot.descriptors);
  }
  // a radius in multiples of the measured resolution: -k means k * resolution
  pcl_adapter::FeatureParams rel;
  rel.keypoint_radius = -10.0f;
  const pcl_adapter::CloudFeatures r = pcl_adapter::extract_features(*model, rel);
  CHECK(r.keypoints.size() > shot.keypoints.size() / 4);
  CHECK(r.keypoints.size() < shot.keypoints.size() * 4);
}

TEST_CASE("with mask_support a masked keypoint's SHOT sees the masked points only, as on the object alone",
          "[pcl][features]") {
  REQUIRE_DATA(data);
  using P = pcl::PointXYZRGBA;
  const auto model = pcl_adapter::load_cloud<P>(data + "/milk/milk_model.pcd");
  // a sheet ("the table") 1.5 cm beside the carton's lowest x: farther than the normals' 1 cm radius, so
  // no normal changes, but within the 4 cm SHOT support of the keypoints on that side
  Eigen::Vector3f mn = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity()), mx = -mn;
  for (const P& q : *model)
    if (std::isfinite(q.x)) mn = mn.cwiseMin(q.getVector3fMap()), mx = mx.cwiseMax(q.getVector3fMap());
  pcl::PointCloud<P> with_sheet = *model;
  std::vector<std::uint32_t> mask(model->size(), 1);
  for (float y = mn.y() - 0.05f; y <= mx.y() + 0.05f; y += 0.004f)
    for (float z = mn.z() - 0.05f; z <= mx.z() + 0.05f; z += 0.004f) {
      P q = model->front();
      q.x = mn.x() - 0.015f, q.y = y, q.z = z;
      with_sheet.push_back(q);
      mask.push_back(0);
    }
  with_sheet.width = std::uint32_t(with_sheet.size());
  with_sheet.height = 1;
  pcl_adapter::FeatureParams p;
  p.shot_radius = 0.04f;
  p.organized_normals = false;  // the same normal estimator on all three clouds
  const pcl_adapter::CloudFeatures alone = pcl_adapter::extract_features(*model, p);
  p.mask_support = true;
  const pcl_adapter::CloudFeatures masked = pcl_adapter::extract_features(with_sheet, p, &mask);
  p.mask_support = false;
  const pcl_adapter::CloudFeatures seen = pcl_adapter::extract_features(with_sheet, p, &mask);
  REQUIRE(alone.keypoints.size() > 100);
  REQUIRE(masked.keypoints.size() == alone.keypoints.size());
  REQUIRE(seen.keypoints.size() == alone.keypoints.size());
  float masked_diff = 0, seen_diff = 0;
  for (std::size_t k = 0; k < alone.keypoints.size(); ++k) {
    CHECK(masked.surface.points.col(Eigen::Index(masked.keypoints[k]))
              .isApprox(alone.surface.points.col(Eigen::Index(alone.keypoints[k]))));
    masked_diff = std::max(
        masked_diff,
        (masked.descriptors.row(Eigen::Index(k)) - alone.descriptors.row(Eigen::Index(k))).cwiseAbs().maxCoeff());
    seen_diff = std::max(
        seen_diff,
        (seen.descriptors.row(Eigen::Index(k)) - alone.descriptors.row(Eigen::Index(k))).cwiseAbs().maxCoeff());
  }
  CHECK(masked_diff < 1e-4f);
  CHECK(seen_diff > 0.05f);  // without it the sheet is in the supports near it
}

namespace {
// A descriptor type of the test's own: each row is its keypoint's position and normal and the number of its
// neighbours that the search hands out, so the rows tell which point and which support each was computed from;
// keypoints 3, 10, 17, ... get a NaN and 5, 16, 27, ... zeros (no descriptor, both).
struct ProbeDescriptor {
  float radius = 0.03f;
  std::size_t rows = 0;  // > 0: gives this many rows, whatever the keypoints
  bool none = false;     // gives a 0 x 0 matrix
  mutable std::size_t calls = 0;
  std::size_t dim() const { return 8; }
  float support_radius() const { return radius; }
  template <class PointT>
  DescriptorMatrix compute(const pcl_adapter::DescriptorInput<PointT>& in) const {
    ++calls;
    if (none) return {};
    const std::size_t n = in.keypoints->size();
    REQUIRE(in.keypoint_normals->size() == n);
    REQUIRE(in.surface_normals->size() == in.surface->size());
    DescriptorMatrix out(Eigen::Index(rows > 0 ? rows : n), 8);
    for (std::size_t k = 0; k < std::size_t(out.rows()); ++k) {
      pcl::Indices idx;
      std::vector<float> sq;
      in.search->radiusSearch(*in.keypoints, pcl::index_t(k % n), in.radius, idx, sq);
      const Eigen::Vector3f p = (*in.keypoints)[k % n].getVector3fMap();
      const Eigen::Vector3f nrm = (*in.keypoint_normals)[k % n].getNormalVector3fMap();
      out.row(Eigen::Index(k)) << p.x(), p.y(), p.z(), nrm.x(), nrm.y(), nrm.z(), float(idx.size()), 1.0f;
      if (k % 7 == 3) out(Eigen::Index(k), 7) = std::numeric_limits<float>::quiet_NaN();
      if (k % 11 == 5) out.row(Eigen::Index(k)).setZero();
    }
    return out;
  }
};
}  // namespace

TEST_CASE("a descriptor type of the user's own gets each keypoint with its normal and support, in order",
          "[pcl][features]") {
  using Catch::Contains;
  using P = pcl::PointXYZRGBA;
  // a sphere of 5 cm radius 0.5 m in front of the sensor, 6000 points spread evenly (a Fibonacci lattice)
  auto model = std::make_shared<pcl::PointCloud<P>>();
  for (int i = 0; i < 6000; ++i) {
    const float z = 1.0f - 2.0f * (float(i) + 0.5f) / 6000.0f, r = std::sqrt(1.0f - z * z);
    const float phi = 2.39996323f * float(i);
    P q;
    q.x = 0.05f * r * std::cos(phi), q.y = 0.05f * r * std::sin(phi), q.z = 0.5f + 0.05f * z;
    q.r = q.g = q.b = 128;
    model->push_back(q);
  }
  pcl_adapter::FeatureParams p;
  p.keypoint_radius = 0.015f;
  const ProbeDescriptor probe;
  const pcl_adapter::CloudFeatures f = pcl_adapter::extract_features(*model, p, probe);
  CHECK(probe.calls == 1);
  REQUIRE(f.descriptors.cols() == 8);
  REQUIRE(f.keypoints.size() == std::size_t(f.descriptors.rows()));
  const std::size_t candidates = f.keypoints.size() + f.dropped_descriptors;
  std::size_t dropped = 0;
  for (std::size_t k = 0; k < candidates; ++k) dropped += k % 7 == 3 || k % 11 == 5;
  REQUIRE(candidates > 50);
  CHECK(f.dropped_descriptors == dropped);
  const float r2 = probe.radius * probe.radius;
  for (std::size_t r = 0; r < f.keypoints.size(); ++r) {
    const Eigen::Vector3f kp = f.surface.points.col(Eigen::Index(f.keypoints[r]));
    const auto row = f.descriptors.row(Eigen::Index(r));
    // the row of keypoint r, its oriented normal, and every surface point within the radius as its support
    CHECK(row.head<3>().transpose() == kp);
    CHECK(row.segment<3>(3).transpose().isApprox(f.surface.normals.col(Eigen::Index(f.keypoints[r])), 1e-5f));
    Eigen::Index within = 0;
    for (Eigen::Index i = 0; i < f.surface.points.cols(); ++i)
      within += (f.surface.points.col(i) - kp).squaredNorm() < r2;
    CHECK(row(6) == float(within));
  }
  // the same neighbours from PCL's KD tree
  pcl_adapter::FeatureParams kd = p;
  kd.grid_search = false;
  CHECK(pcl_adapter::extract_features(*model, kd, probe).descriptors == f.descriptors);
  // a type that gives other than one row per keypoint is refused, naming the counts
  ProbeDescriptor short_rows;
  short_rows.rows = 10;
  CHECK_THROWS_WITH(
      pcl_adapter::extract_features(*model, p, short_rows),
      Contains("the descriptor type gave 10 x 8 values for " + std::to_string(candidates) + " keypoints"));
  // SHOT-colour is SHOT's descriptor type for point types with RGB only
  pcl::PointCloud<pcl::PointXYZ> xyz;
  pcl::copyPointCloud(*model, xyz);
  CHECK_THROWS_WITH(pcl_adapter::extract_features(xyz, p, pcl_adapter::ShotDescriptor{0.04f, true}),
                    Contains("SHOT-colour needs a point type with RGB"));
  // a mask that leaves no point: no keypoint, and a type may then give an empty matrix of any shape (0 x 0 here)
  const std::vector<std::uint32_t> none(model->size(), 0);
  ProbeDescriptor empty;
  empty.none = true;
  const pcl_adapter::CloudFeatures nothing = pcl_adapter::extract_features(*model, p, empty, &none);
  CHECK(nothing.keypoints.empty());
  CHECK(nothing.dropped_descriptors == 0);
  static_assert(pcl_adapter::is_descriptor_type_v<pcl_adapter::ShotDescriptor>);
  static_assert(!pcl_adapter::is_descriptor_type_v<std::vector<std::uint32_t>*>);
  static_assert(pcl_adapter::pcl_detail::computes_for_v<ProbeDescriptor, P>);
  static_assert(!pcl_adapter::pcl_detail::computes_for_v<std::vector<float>, P>);
}

TEST_CASE("integral-image normals equal PCL's IntegralImageNormalEstimation on the milk scene", "[pcl][features]") {
  REQUIRE_DATA(data);
  const auto scene = pcl_adapter::load_cloud<pcl::PointXYZRGBA>(data + "/milk/milk_scene.pcd");
  REQUIRE(scene->isOrganized());
  pcl::IntegralImageNormalEstimation<pcl::PointXYZRGBA, pcl::Normal> ne;
  ne.setNormalEstimationMethod(ne.AVERAGE_3D_GRADIENT);
  ne.setMaxDepthChangeFactor(0.02f);
  ne.setNormalSmoothingSize(10.0f);
  ne.setInputCloud(scene);
  pcl::PointCloud<pcl::Normal> ref;
  ne.compute(ref);
  const std::vector<Eigen::Vector3f> ours = pcl_adapter::integral_image_normals(*scene, 0.02f, 10.0f, 2);
  REQUIRE(ours.size() == ref.size());
  std::size_t both = 0, differ = 0;
  float worst = 0.0f;
  for (std::size_t i = 0; i < ours.size(); ++i) {
    const Eigen::Vector3f r = ref[i].getNormalVector3fMap();
    if (r.allFinite() != ours[i].allFinite()) {
      ++differ;
      continue;
    }
    if (!r.allFinite()) continue;
    ++both;
    worst = std::max(worst, std::min((r - ours[i]).norm(), (r + ours[i]).norm()));  // PCL turns them to the viewpoint
  }
  CHECK(differ == 0);
  CHECK(both > 200000);
  CHECK(worst < 1e-4f);
  CHECK_THROWS_AS(pcl_adapter::integral_image_normals(*scene, 0.02f, 0.0f), c2f::invalid_argument);
  pcl::PointCloud<pcl::PointXYZRGBA> flat = *scene;
  flat.width = std::uint32_t(flat.size());
  flat.height = 1;
  CHECK_THROWS_AS(pcl_adapter::integral_image_normals(flat, 0.02f, 10.0f), c2f::invalid_argument);
}

TEST_CASE("edge normals: the band integral images leave near a depth step and holes gets its own side's plane",
          "[pcl][features]") {
  // a box face at z = 1 m in front of a wall tilted about y (z = 1.5 + 0.2 x), 120 x 90 pixels, fx = fy = 525,
  // with holes (NaN) on both
  pcl::PointCloud<pcl::PointXYZ> c(120, 90);
  auto on_box = [](int u, int v) { return u >= 40 && u < 80 && v >= 30 && v < 60; };
  for (int v = 0; v < 90; ++v)
    for (int u = 0; u < 120; ++u) {
      const float rx = (float(u) - 59.5f) / 525.0f, ry = (float(v) - 44.5f) / 525.0f;
      const float z = on_box(u, v) ? 1.0f : 1.5f / (1.0f - 0.2f * rx);  // the ray (rx, ry, 1) z meets the plane
      pcl::PointXYZ& p = c(std::uint32_t(u), std::uint32_t(v));
      p.x = rx * z, p.y = ry * z, p.z = z;
      if ((u * 7 + v * 13) % 97 == 0) p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
    }
  std::vector<Eigen::Vector3f> n = pcl_adapter::integral_image_normals(c, 0.02f, 10.0f, 2);
  std::size_t finite = 0, missing = 0;
  for (std::size_t i = 0; i < c.size(); ++i)
    if (std::isfinite(c[i].z)) ++finite, missing += !n[i].allFinite();
  REQUIRE(missing > finite / 4);  // the border, the step and the holes: a wide band without normals
  const std::vector<Eigen::Vector3f> before = n;
  const std::size_t filled = pcl_adapter::fill_edge_normals(c, n, 3, 0.01f, 2);
  CHECK(filled == missing);  // every finite point has five points (itself among them) on its side of the step
  const Eigen::Vector3f box(0, 0, 1), wall = Eigen::Vector3f(-0.2f, 0, 1).normalized();
  float worst = 0.0f;
  for (int v = 0; v < 90; ++v)
    for (int u = 0; u < 120; ++u) {
      const std::size_t i = std::size_t(v) * 120 + std::size_t(u);
      if (!std::isfinite(c[i].z)) {
        CHECK_FALSE(n[i].allFinite());
        continue;
      }
      REQUIRE(n[i].allFinite());
      if (before[i].allFinite()) {
        CHECK(n[i] == before[i]);  // integral-image normals stay as they were
        continue;
      }
      CHECK(std::abs(n[i].norm() - 1.0f) < 1e-4f);
      const float cosine = std::abs(n[i].dot(on_box(u, v) ? box : wall));
      worst = std::max(worst, std::acos(std::min(1.0f, cosine)) * 57.2957795f);
    }
  CHECK(worst < 1.0f);  // each side's own plane: the other one is 11 degrees and 50 cm away
  // extract_features keeps those points in the surface (and leaves them out with the fill off)
  pcl_adapter::FeatureParams fp;
  const std::size_t with = pcl_adapter::extract_features(c, fp).surface_index.size();
  fp.edge_normal_radius_px = 0;
  const std::size_t without = pcl_adapter::extract_features(c, fp).surface_index.size();
  CHECK(with == finite);
  CHECK(without == finite - missing);
  // no plane, no normal: a row of points on a line, and a pair of points alone
  pcl::PointCloud<pcl::PointXYZ> thin(20, 20);
  for (auto& p : thin) p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
  for (std::uint32_t u = 0; u < 20; ++u) thin(u, 10) = pcl::PointXYZ(0.002f * float(u), 0.0f, 1.0f);
  thin(3, 3) = pcl::PointXYZ(0.0f, 0.0f, 1.0f), thin(4, 3) = pcl::PointXYZ(0.002f, 0.0f, 1.0f);
  std::vector<Eigen::Vector3f> none(thin.size(), Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
  CHECK(pcl_adapter::fill_edge_normals(thin, none, 3, 0.01f) == 0);
  CHECK(std::none_of(none.begin(), none.end(), [](const Eigen::Vector3f& v) { return v.allFinite(); }));
  CHECK_THROWS_AS(pcl_adapter::fill_edge_normals(c, n, 0, 0.01f), c2f::invalid_argument);
  CHECK_THROWS_AS(pcl_adapter::fill_edge_normals(c, n, 3, 0.0f), c2f::invalid_argument);
  std::vector<Eigen::Vector3f> short_normals(10);
  CHECK_THROWS_AS(pcl_adapter::fill_edge_normals(c, short_normals, 3, 0.01f), c2f::invalid_argument);
  pcl_adapter::FeatureParams bad;
  bad.edge_normal_radius_px = -1;
  CHECK_THROWS_WITH(pcl_adapter::extract_features(c, bad), Catch::Contains("edge_normal_radius_px"));
}

TEST_CASE("the SHOT search surface keeps every point within the radius of a keypoint", "[pcl][features]") {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-0.3f, 0.3f);
  Eigen::Matrix3Xf pts(3, 4000);
  for (Eigen::Index i = 0; i < pts.cols(); ++i) pts.col(i) = Eigen::Vector3f(u(rng), u(rng), 1.0f + u(rng));
  const std::vector<std::size_t> centres = {3, 10, 500, 2222, 3999};
  const float r = 0.05f;
  const std::vector<std::size_t> near = pcl_adapter::pcl_detail::points_near(pts, centres, r);
  CHECK(std::is_sorted(near.begin(), near.end()));
  std::size_t within = 0;
  for (Eigen::Index i = 0; i < pts.cols(); ++i) {
    bool close = false;
    for (std::size_t c : centres) close = close || (pts.col(i) - pts.col(Eigen::Index(c))).norm() <= r;
    if (!close) continue;
    ++within;
    CHECK(std::binary_search(near.begin(), near.end(), std::size_t(i)));
  }
  CHECK(within > 20);
  // a superset, but a small one: the 27 cells of edge r around a centre hold 27 r^3 of the 0.6^3 box
  // (expected 62 points per centre); twice that bounds it
  CHECK(float(near.size()) < 2.0f * float(centres.size()) * 27.0f * 4000.0f * r * r * r / (0.6f * 0.6f * 0.6f));
  CHECK(pcl_adapter::pcl_detail::points_near(pts, {}, r).empty());
}

TEST_CASE("the grid radius search returns what PCL's KD tree returns, in the same order", "[pcl][features]") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-0.2f, 0.2f);
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (int i = 0; i < 6000; ++i) {  // a wavy sheet, as a depth image sees a surface, with a few NaN points
    const float x = u(rng), y = u(rng);
    cloud->push_back({x, y, 1.0f + 0.05f * std::sin(20.0f * x) + 0.002f * u(rng)});
    if (i % 500 == 0) cloud->push_back({NAN, NAN, NAN});
  }
  for (int i = 0; i < 30; ++i) cloud->push_back((*cloud)[std::size_t(i)]);  // duplicates: ties in distance
  pcl::PointCloud<pcl::PointXYZ> queries;
  for (int i = 0; i < 200; ++i) queries.push_back((*cloud)[std::size_t(i * 29)]);
  queries.push_back({0.5f, 0.5f, 0.5f});  // far from every point: no neighbour
  const float r = 0.03f;
  pcl::search::KdTree<pcl::PointXYZ> kd;
  kd.setInputCloud(cloud);
  pcl_adapter::GridRadiusSearch<pcl::PointXYZ> grid(r);
  grid.setInputCloud(cloud);
  grid.cache(queries, r, 2);
  CHECK(grid.size() == cloud->size() - 13);  // the NaN points are not in the grid
  std::size_t compared = 0;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    if (!std::isfinite(queries[q].x)) continue;
    for (const double radius : {double(r), 0.5 * r, 2.5 * r}) {  // the grid's radius (cached), and others
      pcl::Indices ki, gi;
      std::vector<float> kd2, gd2;
      const int nk = kd.radiusSearch(queries[q], radius, ki, kd2);
      const int ng = grid.radiusSearch(queries, pcl::index_t(q), radius, gi, gd2);
      REQUIRE(ng == nk);
      CHECK(gi == ki);
      CHECK(gd2 == kd2);
      compared += std::size_t(nk);
    }
  }
  CHECK(compared > 20000);
  pcl::Indices ki, gi;
  std::vector<float> kd2, gd2;
  CHECK(grid.radiusSearch(queries, pcl::index_t(queries.size() - 1), r, gi, gd2) == 0);
  CHECK(grid.radiusSearch(queries[3], r, gi, gd2, 5) == 5);  // max_nn: the nearest five
  kd.radiusSearch(queries[3], r, ki, kd2, 5);
  CHECK(gi == ki);
  CHECK(grid.nearestKSearch(queries[7], 9, gi, gd2) == 9);
  kd.nearestKSearch(queries[7], 9, ki, kd2);
  CHECK(gd2 == kd2);
  CHECK_THROWS_AS(pcl_adapter::GridRadiusSearch<pcl::PointXYZ>(0.0f), c2f::invalid_argument);
}

TEST_CASE("SHOT on the milk scene is the same with the grid search as with PCL's KD tree", "[pcl][features]") {
  REQUIRE_DATA(data);
  const auto scene = pcl_adapter::load_cloud<pcl::PointXYZRGBA>(data + "/milk/milk_scene.pcd");
  pcl_adapter::FeatureParams p;
  p.keypoint_radius = 0.02f;
  std::vector<std::uint32_t> mask(scene->size(), 0);  // the left half of the image
  for (std::size_t i = 0; i < mask.size(); ++i) mask[i] = (i % scene->width) < scene->width / 2;
  const pcl_adapter::CloudFeatures grid = pcl_adapter::extract_features(*scene, p, &mask);
  p.grid_search = false;
  const pcl_adapter::CloudFeatures kd = pcl_adapter::extract_features(*scene, p, &mask);
  REQUIRE(grid.keypoints == kd.keypoints);
  REQUIRE(grid.descriptors.rows() == kd.descriptors.rows());
  CHECK(grid.descriptors.rows() > 500);
  const float worst = (grid.descriptors - kd.descriptors).cwiseAbs().maxCoeff();
  CHECK(worst < 1e-5f);
}

TEST_CASE("c2f segment writes a labelled cloud organized like the input", "[pcl][segmentation]") {
  REQUIRE_DATA(data);
  const workflow::Scene scene = workflow::Scene::load(data + "/mosd_learn/learn0.pcd");
  const workflow::SceneResult r = workflow::segment(scene);
  REQUIRE(r.num_segments >= 2);
  const std::string out = scratch("labels.pcd").string();
  workflow::write_labels(scene, r.labels, out);
  CHECK_FALSE(fs::exists(out + ".tmp"));
  const workflow::Scene labelled = workflow::Scene::load(out);
  CHECK(labelled.width() == scene.width());
  CHECK(labelled.height() == scene.height());
  CHECK(labelled.labels() == r.labels);
  std::uint32_t max_label = 0;
  for (std::uint32_t l : r.labels) max_label = std::max(max_label, l);
  CHECK(max_label == r.num_segments);  // labels 0 (background) .. n
  CHECK_THROWS_AS(workflow::write_labels(scene, {1, 2, 3}, out), c2f::invalid_argument);
}

TEST_CASE("rendered scenes: c2f synth -> train from views -> recognize -> evaluate finds the objects", "[pcl][synth]") {
  const fs::path dir = scratch("synth_pipeline");  // removed with the scratch folder
  const synth::SynthParams p = small_rendered_set(dir, 1);
  workflow::FeatureSettings fs_;
  fs_.color = true;
  fs_.shot_radius = 0.04f;
  fs_.sift = workflow::have_sift();  // SIFT beside SHOT where built (trained once: its SHOT part is the same)
  const TrainedModels ms = workflow::train(workflow::model_sources((dir / "models").string()), fs_);
  TrainedModels m = ms;  // SHOT alone: the same training with its SIFT features left out
  m.extra_types.clear();
  for (TrainedObject& o : m.objects) o.extra.clear();
  workflow::FeatureSettings shot_only = workflow::FeatureSettings::from_json(ms.metadata);
  shot_only.sift = false;
  m.metadata = shot_only.to_json();
  REQUIRE(m.objects.size() == 3);
  CHECK(m.objects[0].surfaces.size() == 18);
  save_trained_models((dir / "db.c2f").string(), m);
  const workflow::SceneRecognizer rec((dir / "db.c2f").string());
  std::vector<eval::GtScene> truth;
  std::vector<eval::DetScene> found;
  for (const std::string v : {"scene_000_0", "scene_000_1"}) {
    truth.push_back(eval::load_ground_truth((dir / "scenes" / (v + ".json")).string()));
    const workflow::SceneResult r = rec.recognize(workflow::Scene::load((dir / "scenes" / (v + ".pcd")).string()));
    eval::DetScene d{v, {}};
    for (const Detection& det : r.detections)
      d.detections.push_back({det.name, det.T_scene_model.cast<double>(), det.score});
    found.push_back(d);
  }
  const eval::EvalResult r = eval::evaluate(truth, found);
  INFO(eval::report_text(r, eval::EvalParams{}));
  CHECK(r.tp + r.fn == 6);
  CHECK(r.tp >= 5);
  CHECK(r.fp <= 1);
  CHECK(r.mean(&eval::PoseErrors::translation) < 0.01);
  CHECK(r.mean(&eval::PoseErrors::rotation_deg) < 3.0);
  if (workflow::have_sift()) {  // SIFT beside SHOT: every detection SHOT alone made is made again
    REQUIRE(ms.extra_types == std::vector<std::string>{"sift"});
    REQUIRE(ms.objects[0].extra.size() == 1);
    CHECK(ms.objects[0].extra[0].size() >= 12);  // most of the 18 views give SIFT features
    save_trained_models((dir / "db_sift.c2f").string(), ms);
    const workflow::SceneRecognizer rs((dir / "db_sift.c2f").string());
    std::vector<eval::DetScene> found_sift;
    std::size_t sift_matches = 0;
    const std::vector<std::string> sift_views =
        kSanitized ? std::vector<std::string>{"scene_000_0"} : std::vector<std::string>{"scene_000_0", "scene_000_1"};
    for (const std::string& v : sift_views) {
      const workflow::SceneResult res = rs.recognize(workflow::Scene::load((dir / "scenes" / (v + ".pcd")).string()));
      CHECK(res.num_sift_keypoints > 0);
      eval::DetScene d{v, {}};
      for (const Detection& det : res.detections) {
        d.detections.push_back({det.name, det.T_scene_model.cast<double>(), det.score});
        sift_matches += det.stats.extra_matches;
      }
      found_sift.push_back(d);
    }
    const eval::EvalResult rsift = eval::evaluate(truth, found_sift);
    INFO("with SIFT:\n" << eval::report_text(rsift, eval::EvalParams{}));
    CHECK(sift_matches > 0);                   // SIFT correspondences took part
    for (const eval::Match& tp : r.matches) {  // the true positives (of the views recognised again)
      if (std::find(sift_views.begin(), sift_views.end(), tp.scene) == sift_views.end()) continue;
      const bool again = std::any_of(rsift.matches.begin(), rsift.matches.end(), [&](const eval::Match& n) {
        return n.scene == tp.scene && n.object == tp.object;
      });
      INFO(tp.object << " in " << tp.scene);
      CHECK(again);
    }
    CHECK(rsift.fp <= r.fp);
  }
}

#ifdef C2F_TEST_OPENCV
TEST_CASE("a model built from RGB-D frames (c2f build-model) is recognised as well as one trained on the true views",
          "[pcl][opencv][synth]") {
  const fs::path dir = scratch("built_model");  // removed with the scratch folder
  const synth::SynthParams p = small_rendered_set(dir, 2);
  const std::vector<synth::Mesh> meshes = synth::dataset_objects(p);  // meshes[0]: the box
  const std::string name = meshes[0].name;                            // the box: rebuilt from frames
  // frames of the box on a table, around it; the model it gives, put into the mesh's frame through the
  // first camera's true pose (the issue's "aligned at the first frame")
  const test::TurntableSet t = test::turntable(18, 20.0f, &meshes[0]);
  const opencv::BuiltModel built = opencv::build_model(t.frames);
  REQUIRE(built.surfaces.size() == 18);
  const Eigen::Matrix4f T_mesh_model = (t.T_world_object.inverse() * t.T_camera_world[0].inverse()).matrix() *
                                       inverse_pose(built.surfaces[0].T_model_camera);
  std::vector<workflow::LabelledSurface> surfaces;
  for (std::size_t k = 0; k < built.surfaces.size(); ++k)
    surfaces.push_back({std::uint32_t(k), transform_points(T_mesh_model, built.surfaces[k].cloud.points),
                        transform_normals(T_mesh_model, built.surfaces[k].cloud.normals), built.surfaces[k].rgb});
  const fs::path built_dir = dir / "built";
  fs::create_directories(built_dir);
  workflow::write_model_pcd((built_dir / (name + ".pcd")).string(), surfaces);

  workflow::FeatureSettings fs_;
  fs_.color = true;
  fs_.shot_radius = 0.04f;
  // databases of the box alone: its true rendered views, or the built model (one view per label)
  std::vector<workflow::ModelSource> true_views = workflow::model_sources((dir / "models").string());
  true_views.erase(std::remove_if(true_views.begin(), true_views.end(),
                                  [&](const workflow::ModelSource& m) { return m.name != name; }),
                   true_views.end());
  REQUIRE(true_views.size() == 1);
  const auto with_built = workflow::model_sources((built_dir / (name + ".pcd")).string());
  REQUIRE(with_built.size() == 1);
  CHECK(with_built[0].views.size() == 18);  // one view per label
  auto run = [&](const std::vector<workflow::ModelSource>& sources, const std::string& db) {
    save_trained_models((dir / db).string(), workflow::train(sources, fs_));
    const workflow::SceneRecognizer rec((dir / db).string());
    std::vector<eval::GtScene> truth;
    std::vector<eval::DetScene> found;
    const std::vector<std::string> views =
        kSanitized ? std::vector<std::string>{"scene_000_0"}
                   : std::vector<std::string>{"scene_000_0", "scene_000_1", "scene_001_0", "scene_001_1"};
    for (const std::string& v : views) {
      eval::GtScene g = eval::load_ground_truth((dir / "scenes" / (v + ".json")).string());
      eval::DetScene d{v, {}};
      const workflow::SceneResult r = rec.recognize(workflow::Scene::load((dir / "scenes" / (v + ".pcd")).string()));
      for (const Detection& det : r.detections)
        if (det.name == name) d.detections.push_back({det.name, det.T_scene_model.cast<double>(), det.score});
      g.objects.erase(
          std::remove_if(g.objects.begin(), g.objects.end(), [&](const eval::GtObject& o) { return o.object != name; }),
          g.objects.end());
      truth.push_back(g);
      found.push_back(d);
    }
    return eval::evaluate(truth, found);
  };
  const eval::EvalResult base = run(true_views, "true.c2f"), mine = run(with_built, "built.c2f");
  INFO("trained on the true views:\n" << eval::report_text(base, eval::EvalParams{}));
  INFO("trained on the built model:\n" << eval::report_text(mine, eval::EvalParams{}));
  REQUIRE(base.tp + base.fn == (kSanitized ? 1u : 4u));  // the box in 2 scenes x 2 views (ASan: 1 view)
  CHECK(mine.tp >= base.tp);
  CHECK(mine.fp <= base.fp);
  CHECK(mine.mean(&eval::PoseErrors::translation) < 0.01);
  CHECK(mine.mean(&eval::PoseErrors::rotation_deg) < 3.0);
}
#endif

namespace {
// True when the point model maps onto itself, to 2.5% of its diameter (mean distance to the nearest point), under a
// half or quarter turn about one of its principal axes through the centre of its extent along them: its shape alone
// then fixes the pose only up to that turn (a box, a brick, a can), and ADD-S is the error the shape can be held to.
// Measured on the 21 YCB-Video models: 0.9-2.4% for all but the pitcher (4.0%), the drill (5.5%) and the mug (6.1%,
// its handle); the points' own spacing is 1-2% of the diameter.
bool geometrically_symmetric(const Eigen::Matrix3Xf& points) {
  const Eigen::Vector3f mean = points.rowwise().mean();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> es((points.colwise() - mean) *
                                                          (points.colwise() - mean).transpose());
  Eigen::Matrix3Xf q = es.eigenvectors().transpose() * (points.colwise() - mean);  // principal frame
  q = q.colwise() - Eigen::Vector3f(0.5f * (q.rowwise().minCoeff() + q.rowwise().maxCoeff()));
  const IndexedCloud<> cloud(q);
  const double tolerance = 0.025 * approximate_diameter(points);
  for (int axis = 0; axis < 3; ++axis)
    for (const float angle : {float(M_PI), float(M_PI / 2)}) {
      const Eigen::Matrix3Xf turned = Eigen::AngleAxisf(angle, Eigen::Vector3f::Unit(axis)).toRotationMatrix() * q;
      if (mean_nearest_distance(cloud, turned) < tolerance) return true;
    }
  return false;
}
}  // namespace

TEST_CASE("BOP: the YCB-Video frame's three objects from its 21 bare point models, at the defaults", "[pcl][bop]") {
  REQUIRE_DATA(data);
#ifndef C2F_TEST_OPENCV
  WARN("skipped: BOP images need the OpenCV adapter");
  return;
#endif
  const std::string bop_dir = data + "/ycbv_bop";
  std::vector<workflow::ModelSource> sources = workflow::model_sources(bop_dir + "/models");
  REQUIRE(sources.size() == 21);
  CHECK(sources[7].name == "obj_000008");
  CHECK(sources[7].scale == 1e-3);
  workflow::FeatureSettings fs_;
  if (kSanitized) {  // under ASan: the three objects and three look-alike boxes, from fewer views
    sources.erase(std::remove_if(sources.begin(), sources.end(),
                                 [](const workflow::ModelSource& s) {
                                   return s.bop_id != 3 && s.bop_id != 7 && s.bop_id != 8 && s.bop_id != 14 &&
                                          s.bop_id != 16 && s.bop_id != 21;
                                 }),
                  sources.end());
    fs_.model_views = 20;
  }
  const TrainedModels m = workflow::train(sources, fs_);
  REQUIRE(m.objects.size() == sources.size());
  for (const auto& o : m.objects) CHECK(o.surfaces.size() == (kSanitized ? 20u : 42u));  // rendered views
  const workflow::SceneRecognizer rec(m);
  CHECK(rec.settings().shot_radius > 0.03f);  // a quarter of the models' median diameter (0.17 m)
  CHECK(rec.settings().shot_radius < 0.05f);
  const std::string scene_dir = bop_dir + "/test/000001";
  const workflow::Scene scene = workflow::Scene::load_bop(scene_dir, 1);
  CHECK(scene.width() == 640);
  const workflow::SceneResult r = rec.recognize(scene);
  // the results CSV, read back and scored as `c2f evaluate` does
  std::vector<bop::Result> rows;
  for (const Detection& d : r.detections)
    rows.push_back(
        {1, 1, bop::object_id(d.name).value_or(0), d.score, d.T_scene_model.cast<double>(), r.timings.total / 1000.0});
  const std::string csv = scratch("ycbv_results.csv").string();
  bop::write_results_csv(csv, rows);
  const std::vector<eval::GtScene> truth = eval::load_bop_ground_truth(bop_dir + "/test");
  REQUIRE(truth.size() == 1);
  REQUIRE(truth[0].objects.size() == 3);
  const std::vector<eval::DetScene> dets = eval::load_bop_results(csv);
  const eval::BopScores scores = eval::bop_scores(truth, dets);
  CHECK(scores.instances == 3);
  std::size_t found = 0;
  std::vector<bool> used(r.detections.size(), false);
  for (const eval::GtObject& g : truth[0].objects) {
    const auto model = pcl_adapter::load_cloud<pcl::PointXYZ>(g.mesh);
    Eigen::Matrix3Xf pts(3, Eigen::Index(model->size()));
    for (std::size_t i = 0; i < model->size(); ++i) pts.col(Eigen::Index(i)) = 1e-3f * (*model)[i].getVector3fMap();
    const bool symmetric = geometrically_symmetric(pts);
    bool ok = false;
    std::string seen;
    for (std::size_t k = 0; k < r.detections.size() && !ok; ++k) {
      if (used[k] || r.detections[k].name != g.object) continue;
      const eval::PoseErrors e = eval::pose_errors(r.detections[k].T_scene_model.cast<double>(), g);
      seen += " " + std::to_string(1e3 * e.translation) + " mm / " + std::to_string(e.rotation_deg) + " deg / ADD-S " +
              std::to_string(1e3 * e.adds) + " mm;";
      ok = (e.translation < 0.02 && e.rotation_deg < 10.0) || (symmetric && e.adds < 0.01);
      used[k] = ok;
    }
    INFO(g.object << (symmetric ? " (symmetric shape)" : "") << ", its detections:" << seen);
    CHECK(ok);
    found += ok;
  }
  CHECK(found == 3);
  const std::size_t false_positives = std::size_t(std::count(used.begin(), used.end(), false));
  CHECK(false_positives <= 1);
}

TEST_CASE("geometric symmetry of the YCB-Video point models: the boxes are, the mug is not", "[pcl][bop]") {
  REQUIRE_DATA(data);
  auto points = [&](int id) {
    const auto c = pcl_adapter::load_cloud<pcl::PointXYZ>(data + "/ycbv_bop/models/" + bop::object_name(id) + ".ply");
    Eigen::Matrix3Xf p(3, Eigen::Index(c->size()));
    for (std::size_t i = 0; i < c->size(); ++i) p.col(Eigen::Index(i)) = 1e-3f * (*c)[i].getVector3fMap();
    return p;
  };
  CHECK(geometrically_symmetric(points(8)));    // gelatin box
  CHECK(geometrically_symmetric(points(21)));   // foam brick
  CHECK(!geometrically_symmetric(points(14)));  // mug: its handle
  CHECK(!geometrically_symmetric(points(15)));  // power drill
}

TEST_CASE("a scene file in millimetres is read as millimetres, unless the units are given", "[pcl][units]") {
  pcl::PointCloud<pcl::PointXYZRGBA> c;
  for (int i = 0; i < 200; ++i) {
    pcl::PointXYZRGBA p;
    p.x = float(i % 20) * 5.0f, p.y = float(i / 20) * 5.0f, p.z = 850.0f;  // a patch 0.85 m away, in mm
    c.push_back(p);
  }
  const std::string file = scratch("mm_scene.pcd").string();
  REQUIRE(pcl::io::savePCDFileBinary(file, c) == 0);
  const workflow::Scene a = workflow::Scene::load(file);
  CHECK(a.scale() == 1e-3);
  CHECK((*a.cloud().points)[0].z == Approx(0.85f));
  const workflow::Scene b = workflow::Scene::load(file, 1.0);  // told: metres
  CHECK(b.scale() == 1.0);
  CHECK((*b.cloud().points)[0].z == Approx(850.0f));
  CHECK_THROWS_AS(workflow::Scene::load(file, -1.0), c2f::invalid_argument);
  for (auto& p : c) p.getVector3fMap() *= 1e-3f;  // the same in metres stays
  REQUIRE(pcl::io::savePCDFileBinary(file, c) == 0);
  CHECK(workflow::Scene::load(file).scale() == 1.0);
}

TEST_CASE("an unorganized scene far denser than the models is thinned to their spacing, others are not",
          "[pcl][units]") {
  pcl::PointCloud<pcl::PointXYZRGBA> c;  // a curved patch 9 x 9 cm at 0.3 mm spacing, as a laser scans it
  for (int i = 0; i < 300; ++i)
    for (int j = 0; j < 300; ++j) {
      pcl::PointXYZRGBA p;
      p.x = 3e-4f * float(i), p.y = 3e-4f * float(j), p.z = 0.8f + 0.5f * p.x * p.x;
      c.push_back(p);
    }
  const std::string file = scratch("dense_scene.pcd").string();
  REQUIRE(pcl::io::savePCDFileBinary(file, c) == 0);
  const workflow::Scene dense = workflow::Scene::load(file);
  const std::vector<std::size_t> kept = workflow::thinned_points(dense, 0.001f);
  INFO(kept.size() << " of " << c.size() << " points kept");
  CHECK(kept.size() > 90 * 90 / 2);  // about one per square millimetre
  CHECK(kept.size() < 90 * 90 * 2);
  CHECK(std::is_sorted(kept.begin(), kept.end()));
  CHECK(workflow::thinned_points(dense, 0.0004f).empty());  // not much denser than that: as it is
  CHECK(workflow::thinned_points(dense, 0.0f).empty());     // spacing unknown (an older database)
  c.width = 300, c.height = 300;                            // the same points as an organized frame
  REQUIRE(pcl::io::savePCDFileBinary(file, c) == 0);
  CHECK(workflow::thinned_points(workflow::Scene::load(file), 0.001f).empty());
}
