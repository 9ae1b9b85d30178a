// The c2f command-line tool.
//   c2f demo       synth -> train -> recognize -> evaluate on a data set it renders itself   (with PCL)
//   c2f synth      a Willow-like data set rendered from meshes, with exact ground truth
//   c2f train      model clouds or folders of views -> a versioned, checksummed database     (with PCL)
//   c2f recognize  database + scene cloud(s) -> detections (JSON), overlay images              (with PCL)
//   c2f evaluate   detections against ground truth: Table 1, per-axis errors, a PNG plot
//   c2f segment    scene cloud -> the scene with a label per point; --eval: IoU against ground truth
//   c2f features-demo  coarse + fine + validation on synthetic descriptors (no PCL needed)
//   c2f build-model  RGB-D frames of an object -> model PCD (a surface per view) + trajectory (with OpenCV)
#include <unistd.h>
#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>

#include "c2f/bop/dataset.hpp"
#include "c2f/c2f.hpp"
#include "c2f/io/detections.hpp"
#include "common/evaluate.hpp"
#include "common/index_factory.hpp"
#include "common/keep_memory.hpp"
#include "common/plot.hpp"
#include "common/synth.hpp"
#include "common/synthetic_scene.hpp"
#ifdef C2F_HAVE_PCL
#include "c2f/pcl/workflow.hpp"
#endif
#ifdef C2F_HAVE_OPENCV
#include "common/build_model.hpp"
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

int run_demo(const DemoOptions& opt) {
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
  auto db = builder.build(
      [&](c2f::DescriptorView v) { return c2f::workflow::make_descriptor_index(v, opt.index, opt.threads); });
  std::printf("[2/3] trained one merged %s index: %zu surfaces, %zu descriptors (%.2f s)\n", opt.index.c_str(),
              db.num_surfaces(), db.size(), seconds_since(t0));
  c2f::RecognizerParams rp;
  rp.num_threads = opt.threads;
  const c2f::Recognizer<c2f::AnyIndex> rec(std::move(db), world.dense_models(), rp);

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

using c2f::io::pose_json;

// The temporary file being written, removed by the SIGINT/SIGTERM handler (a plain buffer: the handler may
// only call async-signal-safe functions).
char g_pending_tmp[4096] = {};

extern "C" void remove_pending_tmp_and_exit(int sig) {
  if (g_pending_tmp[0] != '\0') ::unlink(g_pending_tmp);
  ::_exit(128 + sig);
}

/// Marks `tmp` as the file a signal must remove (empty: none) for as long as it lives.
struct PendingTmp {
  explicit PendingTmp(const std::string& tmp) {
    if (tmp.size() < sizeof(g_pending_tmp)) std::memcpy(g_pending_tmp, tmp.c_str(), tmp.size() + 1);
  }
  ~PendingTmp() { g_pending_tmp[0] = '\0'; }
  PendingTmp(const PendingTmp&) = delete;
  PendingTmp& operator=(const PendingTmp&) = delete;
};

void write_text_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  const PendingTmp pending(tmp);
  auto fail = [&](const std::string& why) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw std::runtime_error(why);
  };
  {
    std::ofstream f(tmp, std::ios::trunc);
    if (!f) fail("cannot write '" + path + "'");
    f << text;
    f.close();
    if (!f) fail("cannot write '" + path + "' (disk full?)");
  }
  if (!c2f::detail::sync_file(tmp)) fail("cannot sync '" + tmp + "' to disk");
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) fail("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
}

/// Refuses an output path whose folder does not exist, before any work is done for it.
void require_output_folder(const std::string& file, const char* option) {
  if (file.empty()) return;
  const std::filesystem::path parent = std::filesystem::path(file).parent_path();
  c2f::detail::require(parent.empty() || std::filesystem::is_directory(parent), option, " '", file, "': the folder '",
                       parent.string(), "' does not exist");
}

/// Refuses NaN and infinite values of every floating-point option given (CLI11's range checks let NaN
/// through: every comparison with NaN is false).
void require_finite_options(const CLI::App& app) {
  for (const CLI::App* sub : app.get_subcommands()) {
    for (const CLI::Option* o : sub->get_options()) {
      if (o->get_type_name().find("FLOAT") == std::string::npos) continue;  // "FLOAT", "FLOAT:POSITIVE", ...
      for (const std::string& v : o->results()) {
        double x = 0;
        c2f::detail::require(CLI::detail::lexical_cast(v, x) && std::isfinite(x), sub->get_name(), ": ", o->get_name(),
                             " ", v, " is not a finite number");
      }
    }
  }
}

/// The database's recogniser with the index `kind` (auto: its stored graph, else brute force), saying which.
wf::SceneRecognizer load_recognizer(const std::string& db, const c2f::RecognizerParams& p, const std::string& kind) {
  wf::SceneRecognizer rec(db, p, wf::index_factory(kind));
  std::string names;
  for (const std::string& n : rec.index_names()) names += (names.empty() ? "" : ", ") + n;
  const wf::LoadTimings& t = rec.load_timings();
  std::fprintf(
      stderr,
      "c2f: descriptor index: %s; database loaded in %.0f ms (read %.0f, merge %.0f, index %.0f, models %.0f)\n",
      names.c_str(), t.total, t.read, t.database, t.index, t.models);
  return rec;
}

/// The scene result's warnings on standard error, one line each, naming the scene.
void print_warnings(const std::string& scene, const wf::SceneResult& r) {
  for (const std::string& w : r.warnings) std::fprintf(stderr, "c2f: warning: '%s': %s\n", scene.c_str(), w.c_str());
}

/// The detections file of a scene (c2f/io/detections.hpp), named by the scene file's name.
std::string detections_text(const std::string& scene_file, const wf::SceneResult& r) {
  return c2f::io::detections_text(std::filesystem::path(scene_file).filename().string(), r.detections);
}

/// Recognises every scene of a folder: DET/NAME.json per scene and, when `image_dir` is not empty,
/// IMAGE/NAME.png; one progress line each. Returns the scenes' total time [ms].
double recognize_folder(const wf::SceneRecognizer& rec, const std::string& scene_dir, const std::string& det_dir,
                        const std::string& image_dir, const char* indent) {
  namespace fs = std::filesystem;
  fs::create_directories(det_dir);
  if (!image_dir.empty()) fs::create_directories(image_dir);
  const auto files = cloud_files(scene_dir, "--scene");
  double total_ms = 0;
  for (std::size_t i = 0; i < files.size(); ++i) {
    const wf::Scene scene = wf::Scene::load(files[i]);
    const wf::SceneResult r = rec.recognize(scene);
    print_warnings(files[i], r);
    const std::string stem = fs::path(files[i]).stem().string();
    write_text_atomically((fs::path(det_dir) / (stem + ".json")).string(), detections_text(files[i], r));
    if (!image_dir.empty()) rec.write_overlay(scene, r, (fs::path(image_dir) / (stem + ".png")).string());
    total_ms += r.timings.total;
    std::string names;
    for (const auto& d : r.detections) names += " " + d.name;
    std::printf("%s[%zu/%zu] %s: %zu detections in %.0f ms:%s\n", indent, i + 1, files.size(), stem.c_str(),
                r.detections.size(), r.timings.total, names.c_str());
    std::fflush(stdout);
  }
  return total_ms / double(files.size());
}

nlohmann::json explanation_json(const c2f::RecognitionExplanation& e) {
  nlohmann::json segs = nlohmann::json::array(), hyps = nlohmann::json::array();
  for (const auto& sr : e.segments) {
    nlohmann::json cands = nlohmann::json::array();
    for (const auto& c : sr.candidates)
      cands.push_back({{"object", c.name},
                       {"vote_share", c.vote_share},
                       {"surfaces", c.surfaces},
                       {"matches", c.matches},
                       {"min_matches", c.min_matches},
                       {"groups", c.groups},
                       {"hypotheses", c.hypotheses}});
    segs.push_back(
        {{"segment", sr.segment}, {"points", sr.points}, {"keypoints", sr.keypoints}, {"candidates", cands}});
  }
  for (const auto& h : e.hypotheses)
    hyps.push_back({{"segment", h.segment},
                    {"object", h.name},
                    {"group", h.group},
                    {"group_size", h.group_size},
                    {"ransac_inliers", h.ransac_inliers},
                    {"required_inliers", h.required_inliers},
                    {"score", h.score},
                    {"model_inlier_ratio", h.model_inlier_ratio},
                    {"scene_inlier_ratio", h.scene_inlier_ratio},
                    {"free_space_violation", h.free_space_violation},
                    {"colour_correlation", std::isfinite(h.colour_correlation) ? nlohmann::json(h.colour_correlation)
                                                                               : nlohmann::json(nullptr)},
                    {"T_scene_model", pose_json(h.T_scene_model)},
                    {"stage", c2f::stage_name(h.stage)},
                    {"reason", h.reason}});
  return {{"segments", segs}, {"hypotheses", hyps}};
}

/// `OUT.explain.json` beside an output file or folder OUT (its extension replaced).
std::string explain_file(const std::string& out) {
  std::filesystem::path p(out);
  if (p.has_extension() && !std::filesystem::is_directory(p)) p.replace_extension();
  return p.string() + ".explain.json";
}

/// The stage times and each detection's statistics (recognize -v), to standard error.
void print_scene_result(const wf::SceneResult& r) {
  const auto& t = r.timings;
  std::fprintf(stderr,
               "time [ms]: load %.0f | thinning %.0f | normals %.0f | keypoints %.0f | SHOT %.0f | SIFT %.0f | "
               "segmentation %.0f "
               "(plane %.0f, supervoxels %.0f, merge %.0f) | recognition %.0f (of which coarse %.0f, fine %.0f in the "
               "segments with detections) | total %.0f\n",
               t.load, t.thinning, t.normals, t.keypoints, t.shot, t.sift, t.segmentation, t.segmentation_plane,
               t.segmentation_supervoxels, t.segmentation_merge, t.recognition, t.coarse, t.fine, t.total);
  std::fprintf(stderr, "%zu segments, %zu keypoints (%zu descriptors dropped), %zu detections\n", r.num_segments,
               r.num_keypoints, r.dropped_descriptors, r.detections.size());
  for (const auto& d : r.detections)
    std::fprintf(stderr,
                 "  %s score %.3f | segment %zu: %zu matches, group %zu, RANSAC %zu inliers, ICP %s (rmse %.2f mm), "
                 "S(A,B) %.2f, scene inliers %.2f, model inliers %.2f, free-space violations %.2f%s%s\n",
                 d.name.c_str(), d.score, d.segments.front(), d.stats.matches, d.stats.group_size,
                 d.stats.ransac_inliers, d.stats.icp_converged ? "converged" : "not converged", 1000 * d.stats.icp_rmse,
                 d.stats.histogram_intersection, d.stats.scene_inlier_ratio, d.stats.model_inlier_ratio,
                 d.stats.free_space_violation,
                 std::isfinite(d.stats.colour_correlation)
                     ? (", colours " + std::to_string(d.stats.colour_correlation).substr(0, 5)).c_str()
                     : "",
                 d.stats.turn ? (", turned " + std::to_string(d.stats.turn) + " steps about its axis").c_str() : "");
}

/// True when `dir` is a BOP scene folder or a folder of them (e.g. BOP/test).
bool is_bop_scenes(const std::string& dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) return false;
  if (c2f::bop::is_scene_dir(dir)) return true;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory() && c2f::bop::is_scene_dir(e.path().string())) return true;
  return false;
}

/// Recognises every image of BOP scenes: a results CSV (BOP's format) when `out` ends in .csv, else a
/// folder of SCENE_IMAGE.json detections; one progress line per image.
void recognize_bop(const wf::SceneRecognizer& rec, const std::string& scenes, const std::string& out,
                   const std::string& image_dir, bool verbose, bool explain) {
  nlohmann::json explained = nlohmann::json::array();
  namespace fs = std::filesystem;
  const bool csv = out.size() >= 4 && out.compare(out.size() - 4, 4, ".csv") == 0;
  c2f::detail::require(!out.empty(),
                       "recognize: --out FILE.csv (BOP's results) or --out FOLDER is required with BOP scenes");
  if (!csv) fs::create_directories(out);
  if (!image_dir.empty()) fs::create_directories(image_dir);
  std::vector<c2f::bop::Result> results;
  const auto dirs = c2f::bop::scene_dirs(scenes);
  std::size_t images = 0, done = 0;
  std::vector<std::vector<int>> ids;
  for (const auto& d : dirs) ids.push_back(wf::bop_image_ids(d)), images += ids.back().size();
  for (std::size_t s = 0; s < dirs.size(); ++s) {
    const int scene_id = c2f::bop::scene_id(dirs[s]);
    for (int im : ids[s]) {
      const wf::Scene scene = wf::Scene::load_bop(dirs[s], im);
      c2f::RecognitionExplanation why;
      const wf::SceneResult r = rec.recognize(scene, verbose ? wf::Log(log_line) : wf::Log(), explain ? &why : nullptr);
      if (!verbose) print_warnings(dirs[s] + " image " + std::to_string(im), r);
      if (verbose) print_scene_result(r);
      if (explain) {
        std::fprintf(stderr, "scene %d image %d:\n%s", scene_id, im, c2f::explanation_text(why).c_str());
        nlohmann::json j = explanation_json(why);
        j["scene_id"] = scene_id, j["im_id"] = im;
        explained.push_back(j);
      }
      char stem[64];
      std::snprintf(stem, sizeof stem, "%06d_%06d", scene_id, im);
      for (const auto& d : r.detections) {
        const auto obj = c2f::bop::object_id(d.name);
        c2f::detail::require(!csv || obj.has_value(), "recognize: object '", d.name,
                             "' has no BOP id (train from a BOP models folder, or name the models obj_NNNNNN)");
        c2f::bop::Result row;
        row.scene_id = scene_id, row.im_id = im, row.obj_id = obj.value_or(0), row.score = d.score;
        row.T_scene_model = d.T_scene_model.cast<double>();
        row.time = r.timings.total / 1000.0;
        results.push_back(row);
      }
      if (!csv)
        write_text_atomically((fs::path(out) / (std::string(stem) + ".json")).string(),
                              detections_text(scene.file(), r));
      if (!image_dir.empty())
        rec.write_overlay(scene, r, (fs::path(image_dir) / (std::string(stem) + ".png")).string());
      std::string names;
      for (const auto& d : r.detections) names += " " + d.name;
      std::printf("[%zu/%zu] scene %d image %d: %zu detections in %.0f ms:%s\n", ++done, images, scene_id, im,
                  r.detections.size(), r.timings.total, names.c_str());
      std::fflush(stdout);
    }
  }
  if (csv) {
    c2f::bop::write_results_csv(out, results);
    std::printf("BOP results: %s (%zu rows)\n", out.c_str(), results.size());
  }
  if (explain) {
    write_text_atomically(explain_file(out), explained.dump(1) + "\n");
    std::printf("why: %s\n", explain_file(out).c_str());
  }
}
#endif

struct EvaluateOptions {
  std::string gt, detections, json_out, plot, models;
  c2f::eval::EvalParams params;
  bool no_symmetry = false;
};

/// `c2f evaluate`: prints Table 1; writes the JSON and the plot when asked. Returns the result.
c2f::eval::EvalResult run_evaluate(const EvaluateOptions& o) {
  c2f::eval::EvalParams p = o.params;
  p.symmetry = !o.no_symmetry;
  std::vector<c2f::eval::GtScene> truth;
  const bool bop = c2f::eval::is_bop_scenes(o.gt);
  if (bop)
    truth = c2f::eval::load_bop_ground_truth(o.gt, o.models);
  else
    for (const auto& f : c2f::eval::json_files(o.gt, "--gt")) truth.push_back(c2f::eval::load_ground_truth(f));
  std::vector<c2f::eval::DetScene> dets;
  const bool csv = o.detections.size() >= 4 && o.detections.compare(o.detections.size() - 4, 4, ".csv") == 0;
  if (csv)
    dets = c2f::eval::load_bop_results(o.detections);
  else
    for (const auto& f : c2f::eval::json_files(o.detections, "--detections"))
      dets.push_back(c2f::eval::load_detections(f));
  const c2f::eval::EvalResult r = c2f::eval::evaluate(truth, dets, p);
  std::printf("%s", c2f::eval::report_text(r, p).c_str());
  c2f::eval::BopScores bs;
  if (bop) {
    bs = c2f::eval::bop_scores(truth, dets);
    std::printf("%s", c2f::eval::bop_report_text(bs).c_str());
  }
  if (!o.json_out.empty()) {
    std::ofstream f(o.json_out);
    nlohmann::json j = nlohmann::json::parse(c2f::eval::report_json(r, p));
    if (bop)
      j["bop"] = {{"ar_mssd", bs.ar_mssd},       {"ar_mspd", bs.ar_mspd},     {"ar", bs.ar},
                  {"add_recall", bs.add_recall}, {"instances", bs.instances}, {"time_s", bs.mean_time}};
    f << j.dump(2) << "\n";
    c2f::detail::require(bool(f), "cannot write '", o.json_out, "'");
    std::printf("evaluation JSON: %s\n", o.json_out.c_str());
  }
  if (!o.plot.empty()) {
    const c2f::plot::Image img = c2f::plot::per_axis_error_figure(
        r.translation_axes_mm(), r.rotation_axes_deg(), "pose errors per axis (camera frame), true positives");
#ifdef C2F_HAVE_PCL
    wf::write_png(o.plot, img.rgb, img.width, img.height);
#else
    c2f::detail::throw_invalid("--plot: PNG output needs the tool built with PCL");
#endif
    std::printf("per-axis error plot: %s\n", o.plot.c_str());
  }
  return r;
}

#ifdef C2F_HAVE_PCL
struct SynthDemoOptions {
  std::string out = "c2f_demo", meshes;
  std::string index = wf::have_hnsw() ? "hnsw" : "brute_force";
  std::size_t objects = 8, scenes = 6, views = 4;
  std::uint64_t seed = 1;
};

/// `c2f demo`: synth -> train -> recognize -> evaluate.
int run_synth_demo(const SynthDemoOptions& o) {
  namespace fs = std::filesystem;
  const fs::path out(o.out);
  auto t0 = Clock::now();
  c2f::synth::SynthParams sp;
  sp.meshes_dir = o.meshes;
  sp.objects = o.objects;
  sp.scenes = o.scenes;
  sp.views_per_scene = o.views;
  sp.seed = o.seed;
  std::printf("[1/4] synth: %zu objects x %zu training views, %zu scenes x %zu views -> %s\n", o.objects,
              sp.training_views, o.scenes, o.views, out.string().c_str());
  std::fflush(stdout);
  c2f::synth::write_dataset(out.string(), sp, [](const std::string& s) {
    std::printf("      %s\n", s.c_str());
    std::fflush(stdout);
  });
  std::printf("      done in %.1f s\n", seconds_since(t0));
  t0 = Clock::now();
  std::printf("[2/4] train: %s (SHOT-colour, support 4 cm, keypoints every 1 cm)\n", (out / "db.c2f").string().c_str());
  std::fflush(stdout);
  const auto sources = wf::model_sources((out / "models").string());
  // SHOT-colour with a 4 cm support: on these rendered boxes, cans and bottles SHOT352 at 2 cm finds
  // about half of the objects (docs/benchmarks.md); texture and a wider support see past flat faces
  wf::FeatureSettings features;
  features.color = true;
  features.shot_radius = 0.04f;
  c2f::TrainedModels m = wf::train(sources, features, [](const std::string& s) {
    std::printf("      %s\n", s.c_str());
    std::fflush(stdout);
  });
  wf::store_graph_index(m, o.index == "hnsw" ? "hnsw" : "none", [](const std::string& s) {
    std::printf("      %s\n", s.c_str());
    std::fflush(stdout);
  });
  c2f::save_trained_models((out / "db.c2f").string(), m);
  std::printf("      done in %.1f s\n", seconds_since(t0));
  t0 = Clock::now();
  std::printf("[3/4] recognize the scene views (merged index: %s)\n", o.index.c_str());
  std::fflush(stdout);
  const wf::SceneRecognizer rec((out / "db.c2f").string(), wf::scene_recognizer_defaults());  // the stored graph
  fs::remove_all(out / "detections");  // the demo's own outputs of an earlier run
  fs::remove_all(out / "overlays");
  const double per_scene_ms = recognize_folder(rec, (out / "scenes").string(), (out / "detections").string(),
                                               (out / "overlays").string(), "      ");
  std::printf("      done in %.1f s (%.0f ms per scene view)\n", seconds_since(t0), per_scene_ms);
  std::printf("[4/4] evaluate\n");
  EvaluateOptions eo;
  eo.gt = (out / "scenes").string();
  eo.detections = (out / "detections").string();
  eo.json_out = (out / "evaluation.json").string();
  eo.plot = (out / "per_axis_errors.png").string();
  run_evaluate(eo);
  std::printf("overlays: %s/\n", (out / "overlays").string().c_str());
  return 0;
}
#endif

}  // namespace

int main(int argc, char** argv) {
  c2f::workflow::keep_freed_memory();  // scene after scene: no fresh pages for every scene
#ifdef C2F_HAVE_PCL
  c2f::workflow::quiet_pcl_console();  // PCL warns about NaN points; the tool reports what matters itself
#endif
  CLI::App app{"c2f: coarse-to-fine recognition of known objects in RGB-D scenes"};
  app.require_subcommand(1);
  DemoOptions opt;
  auto* demo =
      app.add_subcommand("features-demo", "coarse + fine + validation on synthetic descriptors (no PCL needed)");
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
  c2f::synth::SynthParams sp;
  std::string synth_out;
  bool no_noise = false;
  auto* synth = app.add_subcommand("synth", "render a Willow-like data set with exact ground truth");
  synth->add_option("--out", synth_out, "output folder")->required();
  synth->add_option("--meshes", sp.meshes_dir,
                    "folder of NAME.obj / NAME.ply meshes or NAME/ folders (default: generated objects)");
  synth->add_option("--objects", sp.objects, "objects (0 = all)");
  synth->add_option("--scenes", sp.scenes, "scene layouts")->check(CLI::Range(0, 10000));
  synth->add_option("--views", sp.views_per_scene, "viewpoints per scene")->check(CLI::Range(1, 64));
  synth->add_option("--training-views", sp.training_views, "training views per object")->check(CLI::Range(1, 360));
  synth->add_option("--seed", sp.seed, "seed");
  synth->add_flag("--no-noise", no_noise, "exact depth, no sensor model");
  synth->add_option("--gap", sp.gap, "smallest gap between objects [m] (0: touching where round)")
      ->check(CLI::Range(0.0, 1.0));
  synth->add_flag("--point-models", sp.point_models,
                  "models as bare point clouds (NAME.ply: points only, mm, origin 0.3-0.6 m away) instead of views");
  synth->add_option("--point-model-points", sp.point_model_points, "points of each point model")
      ->check(CLI::Range(100, 10000000));
  synth
      ->add_option("--clutter", sp.clutter, "pieces of clutter on the table besides the distractors (50: 50+ segments)")
      ->check(CLI::Range(0, 500));
  synth->add_flag("--laser", sp.laser,
                  "scenes as a laser scanner gives them: unorganized, no colour, sub-millimetre spacing, cropped to "
                  "the objects");
  synth->add_option("--laser-factor", sp.laser_factor, "the laser's resolution over the camera's (1-8)")
      ->check(CLI::Range(1, 8));
  EvaluateOptions eo;
  auto* evalc = app.add_subcommand("evaluate", "score detections against ground truth (Table 1, per-axis errors)");
  evalc->add_option("--gt", eo.gt, "ground-truth JSON, a folder of them, or BOP scenes (BOP/test, BOP/test/SCENE)")
      ->required();
  evalc
      ->add_option("--detections", eo.detections,
                   "detections JSON (c2f recognize --out), a folder of them, or BOP results (.csv)")
      ->required();
  evalc->add_option("--max-translation", eo.params.max_translation, "true-positive threshold [m]")
      ->check(CLI::PositiveNumber);
  evalc->add_option("--max-rotation", eo.params.max_rotation_deg, "true-positive threshold [deg]")
      ->check(CLI::PositiveNumber);
  evalc->add_option("--min-visible", eo.params.min_visible, "instances seen less are not counted")
      ->check(CLI::Range(0.0, 1.0));
  evalc->add_flag("--no-symmetry", eo.no_symmetry, "ignore the ground truth's symmetries");
  evalc->add_option("--models", eo.models, "BOP: the models folder (default: BOP/models beside BOP/test)");
  evalc->add_option("--json", eo.json_out, "write the evaluation as JSON");
  evalc->add_option("--plot", eo.plot, "write a PNG of the per-axis errors");
#ifdef C2F_HAVE_PCL
  SynthDemoOptions so;
  auto* sdemo = app.add_subcommand("demo", "synth -> train -> recognize -> evaluate on a data set it renders itself");
  sdemo->add_option("--out", so.out, "working folder");
  sdemo->add_option("--meshes", so.meshes, "meshes to render (default: generated objects)");
  sdemo->add_option("--objects", so.objects, "objects")->check(CLI::Range(1, 100));
  sdemo->add_option("--scenes", so.scenes, "scene layouts")->check(CLI::Range(1, 1000));
  sdemo->add_option("--views", so.views, "viewpoints per scene")->check(CLI::Range(1, 64));
  sdemo->add_option("--seed", so.seed, "seed");
  sdemo
      ->add_option("--index", so.index,
                   "merged descriptor index: hnsw (approximate graph; the default where built) or brute_force (exact)")
      ->check(CLI::IsMember(wf::have_hnsw() ? std::vector<std::string>{"hnsw", "brute_force"}
                                            : std::vector<std::string>{"brute_force"}));
  std::string models_dir, db_file, scene_file, out_file, image_file, eval_dir;
  wf::FeatureSettings fs;
  bool verbose = false;
  auto* train =
      app.add_subcommand("train", "train a database from model clouds (NAME.pcd / NAME.ply) or folders of views");
  train
      ->add_option("--models", models_dir,
                   "a model file, or a folder of model files and NAME/ folders of views with poses")
      ->required();
  train->add_option("--out", db_file, "database file to write")->required();
  train
      ->add_option("--keypoint-radius", fs.model_keypoint_radius,
                   "model keypoint spacing [m] (default: SHOT radius / 4)")
      ->check(CLI::PositiveNumber);
  train
      ->add_option("--scene-keypoint-radius", fs.scene_keypoint_radius,
                   "scene keypoint spacing used by recognize [m] (default: SHOT radius / 4)")
      ->check(CLI::PositiveNumber);
  train
      ->add_option("--shot-radius", fs.shot_radius,
                   "SHOT support radius [m] (default: a quarter of the models' median diameter, 1-10 cm)")
      ->check(CLI::PositiveNumber);
  train
      ->add_option("--model-views", fs.model_views,
                   "complete models (point models, meshes) are trained as views rendered from this many viewpoints; "
                   "-1: auto (42 where a model faces every direction), 0: every file as one view")
      ->check(CLI::Range(-1, 1000));
  train->add_option("--threads", fs.threads, "threads (0 = all cores); the database does not depend on it")
      ->check(CLI::NonNegativeNumber);
  std::string train_index = "auto";
  train
      ->add_option("--index", train_index,
                   "graph index to store with the database, so recognize need not build one: hnsw, none, or auto (hnsw "
                   "from " +
                       std::to_string(wf::kAutoGraphRows) + " descriptors on, where the build has hnswlib)")
      ->check(CLI::IsMember({"auto", "hnsw", "none"}));
  train->add_flag("--color", fs.color, "SHOT-colour descriptors (1344-D) instead of SHOT (352-D)");
  train->add_flag("--sift", fs.sift,
                  "also SIFT on the colour image, back-projected to 3D (organized views; needs OpenCV)");
  auto* recog = app.add_subcommand("recognize", "recognise trained objects in a scene cloud");
  recog->add_option("--db", db_file, "database from c2f train")->required();
  recog
      ->add_option("--scene", scene_file,
                   "scene cloud (.pcd / .ply), a folder of them, or BOP scenes (BOP/test or one BOP/test/SCENE)")
      ->required();
  recog->add_option("--out", out_file, "detections JSON (default: standard output); a folder for a folder of scenes");
  recog->add_option("--image", image_file, "overlay PNG of the posed models (organized scenes); a folder for a folder");
  c2f::RecognizerParams rparams = wf::scene_recognizer_defaults();
  recog->add_option("--min-score", rparams.min_score, "verifier score a detection needs, in [0, 1]")
      ->check(CLI::Range(0.0, 1.0));
  recog
      ->add_option("--min-keypoint-support", rparams.min_keypoint_support,
                   "share of a segment's keypoints RANSAC must keep")
      ->check(CLI::Range(0.0, 1.0));
  recog
      ->add_option("--max-free-space-violation", rparams.max_free_space_violation,
                   "share of a hypothesis' visible model points the depth image may see through")
      ->check(CLI::Range(0.0, 1.0));
  recog
      ->add_option("--colour-veto", rparams.colour_veto,
                   "drop detections whose print correlates less with the scene's colours (-1 = off)")
      ->check(CLI::Range(-1.0, 1.0));
  recog
      ->add_option("--icp-anchor-weight", rparams.icp_anchor_weight,
                   "weight of the RANSAC keypoint pairs in ICP (pins symmetric shapes; 0 = off)")
      ->check(CLI::NonNegativeNumber);
  recog
      ->add_option("--candidates", rparams.voting.max_objects,
                   "candidate objects per segment that the coarse stage hands to the fine stage")
      ->check(CLI::Range(1, 1000));
  recog
      ->add_option(
          "--ppf-candidates", rparams.ppf_candidates,
          "of those, how many get point-pair-feature pose hypotheses where the descriptors gave none (0 = off)")
      ->check(CLI::Range(0, 1000));
  recog
      ->add_option("--max-below-plane", rparams.max_below_plane,
                   "share of a hypothesis' model points that may lie below the support plane")
      ->check(CLI::Range(0.0, 1.0));
  recog->add_option("--threads", rparams.num_threads, "threads (0 = all cores); the detections do not depend on it")
      ->check(CLI::NonNegativeNumber);
  recog->add_flag("--verbose,-v", verbose, "print the time of each stage and each detection's statistics");
  bool explain = false;
  std::string scene_units = "auto";
  recog
      ->add_option("--units", scene_units,
                   "units of the scene files: m, mm, or auto (mm when the points lie over 20 units from the sensor)")
      ->check(CLI::IsMember({"auto", "m", "mm"}));
  recog->add_flag("--explain", explain,
                  "print why: per segment the candidates with their votes and matches, per hypothesis the stage that "
                  "ended it and the number that did; also OUT.explain.json beside --out");
  std::string index_kind = "auto";
  recog
      ->add_option("--index", index_kind,
                   "descriptor index: auto (the graph stored in the database, else brute force), brute_force "
                   "(exact), or hnsw (a graph built in this process)")
      ->check(CLI::IsMember({"auto", "brute_force", "hnsw"}));
  auto* segm = app.add_subcommand("segment", "segment a scene: support plane, supervoxels, convexity");
  segm->add_option("--scene", scene_file, "scene cloud (.pcd / .ply)");
  segm->add_option("--out", out_file, "the scene with a label per point (PCD)");
  segm->add_option("--eval", eval_dir, "score against ground-truth labels: a folder of labelled PCDs (or one file)");
#endif
#ifdef C2F_HAVE_OPENCV
  c2f::workflow::BuildModelOptions bo;
  auto* bmodel = app.add_subcommand("build-model", "build a model from RGB-D frames: SIFT, RANSAC + ICP, pose graph");
  bmodel->add_option("--frames", bo.frames, "folder with color/, depth/ and a camera JSON")->required();
  bmodel->add_option("--out", bo.out, "model PCD to write (one labelled surface per view)")->required();
  bmodel->add_option("--trajectory", bo.trajectory, "camera trajectory to write (default: OUT.trajectory.log)");
  bmodel->add_option("--gt-trajectory", bo.gt_trajectory, "compare with this trajectory, aligned at the first frame");
  bmodel->add_flag("--no-plane", bo.no_plane, "no support plane to remove (frames of a room, not of an object)");
  bmodel->add_option("--max-depth", bo.max_depth, "farther depth is dropped [m]")->check(CLI::PositiveNumber);
  bmodel->add_option("--crop-radius", bo.crop_radius, "keep points this close to the object's axis [m] (0 = all)")
      ->check(CLI::NonNegativeNumber);
  bmodel->add_option("--depth-scale", bo.depth_scale, "depth image units per metre")->check(CLI::PositiveNumber);
  bmodel->add_option("--ratio", bo.ratio, "SIFT ratio test")->check(CLI::Range(0.1, 1.0));
#endif
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGINT, remove_pending_tmp_and_exit);
  std::signal(SIGTERM, remove_pending_tmp_and_exit);
#ifdef C2F_HAVE_PCL
  const double scene_scale = scene_units == "m" ? 1.0 : scene_units == "mm" ? 1e-3 : 0.0;
#endif

  try {
    require_finite_options(app);
#ifdef C2F_HAVE_PCL
    if (*train) require_output_folder(db_file, "--out");
    if (*recog && !std::filesystem::is_directory(scene_file) && !is_bop_scenes(scene_file)) {
      require_output_folder(out_file, "--out");
      require_output_folder(image_file, "--image");
    }
#endif
#ifdef C2F_HAVE_OPENCV
    if (*bmodel) return c2f::workflow::run_build_model(bo, log_line);
#endif
#ifdef C2F_HAVE_PCL
    if (*sdemo) return run_synth_demo(so);
    if (*train) {
      const auto t0 = Clock::now();
      const auto sources = wf::model_sources(models_dir, "--models");
      std::fprintf(stderr, "training %zu model(s)\n", sources.size());
      c2f::TrainedModels m = wf::train(sources, fs, log_line);
      if (wf::store_graph_index(m, train_index, log_line))
        std::fprintf(stderr, "stored the graph index with the database (recognize loads it; --index none: no graph)\n");
      const PendingTmp pending(db_file + ".tmp");
      c2f::save_trained_models(db_file, m);
      std::fprintf(stderr, "wrote '%s' (%zu objects) in %.1f s\n", db_file.c_str(), m.objects.size(),
                   seconds_since(t0));
      return 0;
    }
    if (*recog && is_bop_scenes(scene_file)) {
      const wf::SceneRecognizer rec = load_recognizer(db_file, rparams, index_kind);
      recognize_bop(rec, scene_file, out_file, image_file, verbose, explain);
      return 0;
    }
    if (*recog && std::filesystem::is_directory(scene_file)) {
      const wf::SceneRecognizer rec = load_recognizer(db_file, rparams, index_kind);
      c2f::detail::require(!out_file.empty(), "recognize: --out FOLDER is required with a folder of scenes");
      recognize_folder(rec, scene_file, out_file, image_file, "");
      return 0;
    }
    if (*recog) {
      const wf::SceneRecognizer rec = load_recognizer(db_file, rparams, index_kind);
      const wf::Scene scene = wf::Scene::load(scene_file, scene_scale);
      if (scene.scale() != 1.0)
        std::fprintf(stderr, "c2f: '%s' read in millimetres (its points lie %s from the sensor; --units m to refuse)\n",
                     scene_file.c_str(), scene_scale == 0.0 ? "over 20 units" : "as --units says");
      c2f::RecognitionExplanation why;
      const wf::SceneResult r = rec.recognize(scene, verbose ? wf::Log(log_line) : wf::Log(), explain ? &why : nullptr);
      if (!verbose) print_warnings(scene_file, r);
      const std::string out = detections_text(scene_file, r);
      if (explain) {
        std::fprintf(stderr, "%s", c2f::explanation_text(why).c_str());
        if (!out_file.empty()) write_text_atomically(explain_file(out_file), explanation_json(why).dump(1) + "\n");
      }
      if (verbose) print_scene_result(r);
      if (out_file.empty())
        std::fputs(out.c_str(), stdout);
      else
        write_text_atomically(out_file, out);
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
    if (*synth) {
      const auto t0 = Clock::now();
      sp.sensor.noise = !no_noise;
      c2f::synth::write_dataset(synth_out, sp, log_line);
      std::fprintf(stderr, "wrote '%s' in %.1f s\n", synth_out.c_str(), seconds_since(t0));
      return 0;
    }
    if (*evalc) {
      run_evaluate(eo);
      return 0;
    }
    if (*demo) {
      if (opt.index == "hnsw" && !c2f::workflow::have_hnsw()) {
        std::printf("(hnswlib not found at build time: using the brute-force index)\n");
        opt.index = "brute_force";
      }
      return run_demo(opt);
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
