// The c2f command-line tool.
//   c2f demo       the whole pipeline on data it generates itself: synthetic objects (boxes, cylinders)
//                  with descriptors and training views, a merged database, then coarse + fine +
//                  validation on cluttered, occluded scenes, scored against their ground truth.
//   c2f train      model clouds -> a versioned, checksummed database file        (with PCL)
//   c2f recognize  database + scene cloud -> detections (JSON), overlay image     (with PCL)
//   c2f segment    scene cloud -> the scene with a label per point; --eval: IoU against ground truth
// (evaluate / synth / build-model arrive with their stages.)
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>

#include "c2f/c2f.hpp"
#include "common/synthetic_scene.hpp"
#ifdef C2F_HAVE_HNSWLIB
#include "c2f/hnswlib/hnsw_index.hpp"
#endif
#ifdef C2F_HAVE_PCL
#include "common/pcl_workflow.hpp"
#endif

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct DemoOptions {
  std::size_t objects = 6, scenes = 5, per_scene = 3, threads = 0;
  double clutter = 0.5, occlusion = 0.4;
  std::uint64_t seed = 1;
  std::string index = "hnsw";
  bool verbose = false;
};

template <class Index, class Params>
int run_demo(const DemoOptions& opt, const Params& index_params) {
  auto t0 = Clock::now();
  c2f::examples::SyntheticSceneParams sp;
  sp.num_objects = opt.objects;
  sp.clutter = opt.clutter;
  sp.occlusion = opt.occlusion;
  sp.seed = opt.seed;
  const c2f::examples::SyntheticSceneWorld world(sp);
  std::printf("[1/3] generated %zu objects (boxes, cylinders), %zu training views each, %zu-D descriptors (%.2f s)\n",
              opt.objects, sp.views, sp.dim, seconds_since(t0));

  t0 = Clock::now();
  c2f::FeatureDatabaseBuilder builder;
  world.train(builder);
  auto db = builder.build<Index>(index_params);
  std::printf("[2/3] trained one merged %s index: %zu surfaces, %zu descriptors (%.2f s)\n", opt.index.c_str(),
              db.num_surfaces(), db.size(), seconds_since(t0));
  c2f::RecognizerParams rp;
  rp.num_threads = opt.threads;
  const c2f::Recognizer<Index> rec(std::move(db), world.dense_models(), rp);

  std::printf("[3/3] recognising %zu scenes of %zu objects, %.0f%% clutter, %.0f%% occlusion\n", opt.scenes,
              opt.per_scene, 100 * opt.clutter, 100 * opt.occlusion);
  std::mt19937_64 rng(opt.seed * 99991);
  std::size_t tp = 0, fp = 0, fn = 0;
  double sum_t = 0, sum_r = 0, max_t = 0, max_r = 0, total_s = 0;
  for (std::size_t s = 0; s < opt.scenes; ++s) {
    std::vector<std::size_t> ids(opt.objects);
    std::iota(ids.begin(), ids.end(), std::size_t{0});
    std::shuffle(ids.begin(), ids.end(), rng);
    ids.resize(std::min(opt.per_scene, opt.objects));
    const auto scene = world.scene(ids, opt.seed * 1000 + s);
    t0 = Clock::now();
    const auto dets = rec.recognize(scene.segments);
    const double sec = seconds_since(t0);
    total_s += sec;
    std::printf("  scene %zu: %zu segments, %zu detections in %.1f ms\n", s, scene.segments.size(), dets.size(),
                1000 * sec);
    std::vector<bool> matched(ids.size(), false);
    for (const auto& d : dets) {
      std::size_t truth = ids.size();
      for (std::size_t i = 0; i < ids.size(); ++i)
        if (ids[i] == d.object && !matched[i]) truth = i;
      const char* verdict = "FALSE POSITIVE";
      c2f::PoseError e{};
      if (truth < ids.size()) {
        e = c2f::pose_error(d.T_scene_model, scene.T_scene_model[truth]);
        if (e.translation < 0.01 && e.rotation < 5 * M_PI / 180) {
          matched[truth] = true;
          verdict = "ok";
        }
      }
      if (verdict[0] == 'o') {
        ++tp;
        sum_t += e.translation;
        sum_r += e.rotation;
        max_t = std::max(max_t, e.translation);
        max_r = std::max(max_r, e.rotation);
      } else {
        ++fp;
      }
      std::printf("    %-12s score %.2f  error %5.2f mm %5.2f deg  %s\n", d.name.c_str(), d.score, 1000 * e.translation,
                  e.rotation * 180 / M_PI, verdict);
      if (opt.verbose)
        std::printf(
            "      matches %zu, group %zu, RANSAC inliers %zu, ICP %s in %zu it (rmse %.2f mm), S(A,B) %.2f, "
            "scene inliers %.2f | ms: coarse %.1f match %.1f group %.1f ransac %.1f icp %.1f verify %.1f\n",
            d.stats.matches, d.stats.group_size, d.stats.ransac_inliers,
            d.stats.icp_converged ? "converged" : "not converged", d.stats.icp_iterations, 1000 * d.stats.icp_rmse,
            d.stats.histogram_intersection, d.stats.scene_inlier_ratio, d.timings.coarse_ms, d.timings.matching_ms,
            d.timings.grouping_ms, d.timings.ransac_ms, d.timings.icp_ms, d.timings.verification_ms);
    }
    for (std::size_t i = 0; i < ids.size(); ++i)
      if (!matched[i]) {
        ++fn;
        std::printf("    %-12s MISSED\n", world.models()[ids[i]].name.c_str());
      }
  }
  const double recall = tp + fn ? double(tp) / double(tp + fn) : 0,
               precision = tp + fp ? double(tp) / double(tp + fp) : 0;
  std::printf("summary: TP %zu  FP %zu  FN %zu  recall %.3f  precision %.3f\n", tp, fp, fn, recall, precision);
  if (tp)
    std::printf("pose error of true positives: mean %.2f mm / %.2f deg, max %.2f mm / %.2f deg; %.1f ms per scene\n",
                1000 * sum_t / double(tp), sum_r / double(tp) * 180 / M_PI, 1000 * max_t, max_r * 180 / M_PI,
                1000 * total_s / double(opt.scenes));
  return fn == 0 && fp == 0 ? 0 : 1;
}

#ifdef C2F_HAVE_PCL
namespace wf = c2f::workflow;

void log_line(const std::string& s) { std::fprintf(stderr, "%s\n", s.c_str()); }

/// The .pcd / .ply files of a folder (sorted), or the one file given; `option` names it in errors.
std::vector<std::string> cloud_files(const std::string& dir_or_file, const char* option) {
  namespace fs = std::filesystem;
  c2f::detail::require(fs::exists(dir_or_file), option, " '", dir_or_file, "': no such file or directory");
  std::vector<std::string> files;
  if (fs::is_regular_file(dir_or_file)) return {dir_or_file};
  for (const auto& e : fs::directory_iterator(dir_or_file)) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file() && (ext == ".pcd" || ext == ".ply")) files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  c2f::detail::require(!files.empty(), option, " '", dir_or_file, "' holds no .pcd or .ply file");
  return files;
}

nlohmann::json pose_json(const Eigen::Matrix4f& T) {
  nlohmann::json a = nlohmann::json::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) a.push_back(T(r, c));
  return a;
}

void write_text_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::trunc);
    f << text;
    if (!f) throw std::runtime_error("cannot write '" + path + "'");
  }
  std::filesystem::rename(tmp, path);
}
#endif

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"c2f: coarse-to-fine recognition of known objects in RGB-D scenes"};
  app.require_subcommand(1);
  DemoOptions opt;
  auto* demo = app.add_subcommand("demo", "run the whole pipeline on synthetic objects and scenes it generates");
  demo->add_option("--objects", opt.objects, "objects in the database")->check(CLI::Range(1, 500));
  demo->add_option("--scenes", opt.scenes, "scenes to recognise")->check(CLI::Range(1, 1000));
  demo->add_option("--per-scene", opt.per_scene, "objects per scene")->check(CLI::Range(1, 8));
  demo->add_option("--clutter", opt.clutter, "share of scene keypoints on clutter")->check(CLI::Range(0.0, 0.9));
  demo->add_option("--occlusion", opt.occlusion, "share of each object hidden")->check(CLI::Range(0.0, 0.8));
  demo->add_option("--index", opt.index, "merged index: hnsw or brute_force")
      ->check(CLI::IsMember({"hnsw", "brute_force"}));
  demo->add_option("--threads", opt.threads, "threads (0 = all cores)");
  demo->add_option("--seed", opt.seed, "seed of the generated data");
  demo->add_flag("--verbose,-v", opt.verbose, "print stage statistics and timings per detection");
#ifdef C2F_HAVE_PCL
  std::string models_dir, db_file, scene_file, out_file, image_file, eval_dir;
  wf::FeatureSettings fs;
  bool verbose = false;
  auto* train = app.add_subcommand("train", "train a database from model clouds (NAME.pcd / NAME.ply)");
  train->add_option("--models", models_dir, "a model file, or a folder of them")->required();
  train->add_option("--out", db_file, "database file to write")->required();
  train->add_option("--keypoint-radius", fs.model_keypoint_radius, "model keypoint spacing [m]")
      ->check(CLI::PositiveNumber);
  train->add_option("--scene-keypoint-radius", fs.scene_keypoint_radius, "scene keypoint spacing used by recognize [m]")
      ->check(CLI::PositiveNumber);
  train->add_option("--shot-radius", fs.shot_radius, "SHOT support radius [m]")->check(CLI::PositiveNumber);
  train->add_flag("--color", fs.color, "SHOT-colour descriptors (1344-D) instead of SHOT (352-D)");
  auto* recog = app.add_subcommand("recognize", "recognise trained objects in a scene cloud");
  recog->add_option("--db", db_file, "database from c2f train")->required();
  recog->add_option("--scene", scene_file, "scene cloud (.pcd / .ply)")->required();
  recog->add_option("--out", out_file, "detections JSON (default: standard output)");
  recog->add_option("--image", image_file, "overlay PNG of the posed models (organized scenes)");
  recog->add_flag("--verbose,-v", verbose, "print the time of each stage and each detection's statistics");
  auto* segm = app.add_subcommand("segment", "segment a scene: support plane, supervoxels, convexity");
  segm->add_option("--scene", scene_file, "scene cloud (.pcd / .ply)");
  segm->add_option("--out", out_file, "the scene with a label per point (PCD)");
  segm->add_option("--eval", eval_dir, "score against ground-truth labels: a folder of labelled PCDs (or one file)");
#endif
  CLI11_PARSE(app, argc, argv);

  try {
#ifdef C2F_HAVE_PCL
    if (*train) {
      const auto t0 = Clock::now();
      const auto files = cloud_files(models_dir, "--models");
      std::fprintf(stderr, "training %zu model(s)\n", files.size());
      const c2f::TrainedModels m = wf::train(files, fs, log_line);
      c2f::save_trained_models(db_file, m);
      std::fprintf(stderr, "wrote '%s' (%zu objects) in %.1f s\n", db_file.c_str(), m.objects.size(),
                   seconds_since(t0));
      return 0;
    }
    if (*recog) {
      const wf::SceneRecognizer rec(db_file);
      const wf::Scene scene = wf::Scene::load(scene_file);
      const wf::SceneResult r = rec.recognize(scene, verbose ? wf::Log(log_line) : wf::Log());
      nlohmann::json out{{"scene", std::filesystem::path(scene_file).filename().string()},
                         {"detections", nlohmann::json::array()}};
      for (const auto& d : r.detections)
        out["detections"].push_back(
            {{"object", d.name}, {"T_scene_model", pose_json(d.T_scene_model)}, {"score", d.score}});
      if (verbose) {
        const auto& t = r.timings;
        std::fprintf(
            stderr,
            "time [ms]: load %.0f | normals %.0f | keypoints %.0f | SHOT %.0f | segmentation %.0f | "
            "recognition %.0f (of which coarse %.0f, fine %.0f in the segments with detections) | total %.0f\n",
            t.load, t.normals, t.keypoints, t.shot, t.segmentation, t.recognition, t.coarse, t.fine, t.total);
        std::fprintf(stderr, "%zu segments, %zu keypoints (%zu descriptors dropped), %zu detections\n", r.num_segments,
                     r.num_keypoints, r.dropped_descriptors, r.detections.size());
        for (const auto& d : r.detections)
          std::fprintf(
              stderr,
              "  %s score %.3f | segment %zu: %zu matches, group %zu, RANSAC %zu inliers, ICP %s (rmse %.2f mm), "
              "S(A,B) %.2f, scene inliers %.2f, model inliers %.2f\n",
              d.name.c_str(), d.score, d.segments.front(), d.stats.matches, d.stats.group_size, d.stats.ransac_inliers,
              d.stats.icp_converged ? "converged" : "not converged", 1000 * d.stats.icp_rmse,
              d.stats.histogram_intersection, d.stats.scene_inlier_ratio, d.stats.model_inlier_ratio);
      }
      if (out_file.empty())
        std::printf("%s\n", out.dump(2).c_str());
      else
        write_text_atomically(out_file, out.dump(2) + "\n");
      if (!image_file.empty()) rec.write_overlay(scene, r, image_file);
      return 0;
    }
    if (*segm) {
      c2f::detail::require(!scene_file.empty() || !eval_dir.empty(), "segment: give --scene or --eval");
      if (!eval_dir.empty()) {
        const std::vector<std::string> files = cloud_files(eval_dir, "--eval");
        wf::SegmentationScore total;
        for (const auto& f : files) {
          const wf::Scene scene = wf::Scene::load(f);
          c2f::detail::require(!scene.labels().empty(), "--eval: '", f, "' has no label field");
          const wf::SceneResult r = wf::segment(scene);
          const wf::SegmentationScore s = wf::score_segmentation(scene.labels(), r.labels);
          std::printf(
              "%-14s objects %2zu  matched (IoU>=0.5) %2zu (%5.1f%%)  over %zu  under %zu  segments %zu  %.0f ms\n",
              std::filesystem::path(f).filename().string().c_str(), s.objects, s.matched,
              s.objects ? 100.0 * double(s.matched) / double(s.objects) : 0.0, s.over, s.under, s.segments,
              r.timings.segmentation);
          total.objects += s.objects, total.matched += s.matched, total.over += s.over, total.under += s.under,
              total.segments += s.segments;
        }
        std::printf(
            "total: %zu scenes, objects %zu, matched %zu (%.1f%%), over-segmented %zu, under-segmenting segments %zu\n",
            files.size(), total.objects, total.matched,
            total.objects ? 100.0 * double(total.matched) / double(total.objects) : 0.0, total.over, total.under);
        return 0;
      }
      c2f::detail::require(!out_file.empty(), "segment: --out is required with --scene");
      const wf::Scene scene = wf::Scene::load(scene_file);
      wf::write_labels(scene, wf::segment(scene, log_line).labels, out_file);
      return 0;
    }
#endif
    if (*demo) {
#ifdef C2F_HAVE_HNSWLIB
      if (opt.index == "hnsw") return run_demo<c2f::HnswIndex>(opt, c2f::HnswParams{});
#else
      if (opt.index == "hnsw") std::printf("(hnswlib not found at build time: using the brute-force index)\n");
#endif
      c2f::BruteForceParams p;
      p.num_threads = opt.threads;
      return run_demo<c2f::BruteForceIndex>(opt, p);
    }
  } catch (const c2f::invalid_argument& e) {
    std::fprintf(stderr, "c2f: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "c2f: %s\n", e.what());
    return 3;
  }
  return 0;
}
