// willow_scale: recognition at the scale of the Willow Challenge (35 objects x 37 training views) on rendered
// VGA scenes of 4-8 objects with clutter and Kinect-like noise (`c2f synth`'s renderer and sensor model), as
// a user runs it: `c2f train` (the graph index stored with the database where it pays) and SceneRecognizer.
// Per configuration (descriptor types x merged index) in one process: the database's load time and memory,
// the time of every scene (stage by stage), p50 and p95, the first scene after the load, and Table 1.
// Brute force is the baseline in the same run: each configuration's line carries its ratios to it.
//   willow_scale objects=35 features=<f> index=<name> p50_ms= p95_ms= first_ms= load_ms= f1= ...
// The data set and the databases are made once in --work and reused while their parameters match
// (dataset.json, the database's feature settings); delete the folder to start over.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "c2f/core/detail/timer.hpp"
#include "c2f/core/error.hpp"
#include "c2f/pcl/workflow.hpp"
#include "common/evaluate.hpp"
#include "common/index_factory.hpp"
#include "common/keep_memory.hpp"
#include "common/process_memory.hpp"
#include "common/synth.hpp"

namespace fs = std::filesystem;
namespace wf = c2f::workflow;
using c2f::bench::current_mb;
using c2f::bench::peak_mb;
using c2f::bench::reset_peak;
using c2f::detail::Clock;
using c2f::detail::ms_since;

namespace {

/// The q-quantile (0..1) of `v` by the nearest-rank rule (p95 of 20 scenes: the 19th smallest).
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto rank = std::size_t(std::ceil(q * double(v.size())));
  return v[std::min(v.size() - 1, rank == 0 ? 0 : rank - 1)];
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / double(v.size());
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Options {
  std::string work = "willow_scale_data";
  std::size_t objects = 35, scenes = 10, views = 2, clutter = 6, min_per_scene = 4, max_per_scene = 8;
  std::size_t max_scenes = 0;
  std::uint64_t seed = 1;
  int threads = 0;
  bool sift = false, check_threads = false;
  std::vector<std::string> indices = {"auto", "brute_force"};
};

/// The rendered set in o.work (made unless the folder holds one with the same parameters).
void make_dataset(const Options& o) {
  c2f::synth::SynthParams sp;
  sp.objects = o.objects;
  sp.scenes = o.scenes;
  sp.views_per_scene = o.views;
  sp.min_per_scene = o.min_per_scene;
  sp.max_per_scene = o.max_per_scene;
  sp.clutter = o.clutter;
  sp.seed = o.seed;
  const fs::path dir(o.work);
  // a folder written with the same parameters (its stamp file) is reused
  std::ostringstream want;
  want << "objects=" << o.objects << " scenes=" << o.scenes << " views=" << o.views << " clutter=" << o.clutter
       << " per_scene=" << o.min_per_scene << "-" << o.max_per_scene << " seed=" << o.seed;
  const fs::path stamp = dir / "willow_scale.txt";
  if (fs::exists(stamp) && read_text(stamp) == want.str() + "\n") {
    std::printf("data set: %s (reused: %s)\n", dir.string().c_str(), want.str().c_str());
    return;
  }
  fs::remove_all(dir);
  const auto t0 = Clock::now();
  std::printf("data set: rendering %s into %s\n", want.str().c_str(), dir.string().c_str());
  std::fflush(stdout);
  c2f::synth::write_dataset(dir.string(), sp, [](const std::string& s) {
    std::printf("  %s\n", s.c_str());
    std::fflush(stdout);
  });
  std::ofstream(stamp) << want.str() << "\n";
  std::printf("data set: rendered in %.1f s\n", ms_since(t0) / 1000);
}

/// The database of one feature configuration, trained as `c2f train --index auto` trains it (made once).
std::string make_database(const Options& o, bool sift) {
  const fs::path db = fs::path(o.work) / (sift ? "db_shot_color_sift.c2f" : "db_shot_color.c2f");
  if (fs::exists(db)) {
    std::printf("database: %s (reused)\n", db.string().c_str());
    return db.string();
  }
  wf::FeatureSettings features;  // the demo's: SHOT-colour with a 4 cm support (docs/benchmarks.md, demo)
  features.color = true;
  features.shot_radius = 0.04f;
  features.sift = sift;
  features.threads = o.threads;
  const auto t0 = Clock::now();
  c2f::TrainedModels m = wf::train(wf::model_sources((fs::path(o.work) / "models").string()), features);
  const double train_s = ms_since(t0) / 1000;
  const auto t1 = Clock::now();
  const bool graph = wf::store_graph_index(m, "auto");
  const double graph_s = ms_since(t1) / 1000;
  c2f::save_trained_models(db.string() + ".part", m);
  fs::rename(db.string() + ".part", db);
  std::printf("database: %s trained in %.1f s (%zu primary rows), %s, %.0f MB\n", db.string().c_str(), train_s,
              wf::primary_rows(m),
              graph ? ("graph stored in " + std::to_string(int(graph_s)) + " s").c_str() : "no graph",
              double(fs::file_size(db)) / 1e6);
  std::fflush(stdout);
  return db.string();
}

struct SceneSet {
  std::vector<std::string> files;
  std::vector<c2f::eval::GtScene> truth;
};
SceneSet scene_set(const Options& o) {
  SceneSet s;
  for (const auto& f : c2f::eval::json_files((fs::path(o.work) / "scenes").string(), "--work")) {
    const fs::path pcd = fs::path(f).replace_extension(".pcd");
    if (!fs::exists(pcd)) continue;
    s.files.push_back(pcd.string());
    s.truth.push_back(c2f::eval::load_ground_truth(f));
    if (o.max_scenes && s.files.size() == o.max_scenes) break;
  }
  c2f::detail::require(!s.files.empty(), "no scene in '", o.work, "/scenes'");
  return s;
}

/// The figures of one configuration.
struct Run {
  std::string features, index;
  double load_ms = 0, first_ms = 0, p50 = 0, p95 = 0, mean_ms = 0, rss_mb = 0, peak_mb = 0;
  std::vector<double> totals;
  wf::SceneTimings stage_means;
  c2f::eval::EvalResult eval;
  std::vector<std::vector<c2f::Detection>> detections;
};

Run run_configuration(const Options& o, const std::string& db, const std::string& features, const std::string& index,
                      const SceneSet& set, bool check_threads) {
  Run r;
  r.features = features;
  const double rss0 = current_mb();
  reset_peak();
  c2f::RecognizerParams params = wf::scene_recognizer_defaults();
  params.num_threads = std::size_t(std::max(0, o.threads));
  const auto t0 = Clock::now();
  const wf::SceneRecognizer rec(db, params, index == "auto" ? wf::IndexFactory{} : wf::index_factory(index));
  r.load_ms = ms_since(t0);
  r.rss_mb = current_mb() - rss0;
  r.index = rec.index_names().front();
  std::vector<c2f::eval::DetScene> det;
  std::vector<wf::SceneTimings> times;
  for (std::size_t s = 0; s < set.files.size(); ++s) {
    const wf::Scene scene = wf::Scene::load(set.files[s]);
    const wf::SceneResult res = rec.recognize(scene);
    const double ms = res.timings.total - res.timings.load;  // the scene's file read is not recognition
    if (s == 0) r.first_ms = ms_since(t0);                   // the database load, the first file and scene
    r.totals.push_back(ms);
    times.push_back(res.timings);
    c2f::eval::DetScene d;
    d.scene = set.truth[s].scene;
    for (const auto& x : res.detections) d.detections.push_back({x.name, x.T_scene_model.cast<double>(), x.score});
    std::fprintf(stderr, "  %s %s scene %zu/%zu %s: %.0f ms, %zu segments, %zu keypoints, %zu detections\n",
                 features.c_str(), r.index.c_str(), s + 1, set.files.size(), d.scene.c_str(), ms, res.num_segments,
                 res.num_keypoints, res.detections.size());
    det.push_back(std::move(d));
    r.detections.push_back(res.detections);
  }
  r.peak_mb = peak_mb() - rss0;
  r.p50 = quantile(r.totals, 0.5);
  r.p95 = quantile(r.totals, 0.95);
  r.mean_ms = mean(r.totals);
  auto stage = [&](double wf::SceneTimings::*f) {
    std::vector<double> v;
    for (const auto& t : times) v.push_back(t.*f);
    return mean(v);
  };
  r.stage_means.normals = stage(&wf::SceneTimings::normals);
  r.stage_means.keypoints = stage(&wf::SceneTimings::keypoints);
  r.stage_means.shot = stage(&wf::SceneTimings::shot);
  r.stage_means.sift = stage(&wf::SceneTimings::sift);
  r.stage_means.segmentation = stage(&wf::SceneTimings::segmentation);
  r.stage_means.coarse = stage(&wf::SceneTimings::coarse);
  r.stage_means.fine = stage(&wf::SceneTimings::fine);
  r.stage_means.recognition = stage(&wf::SceneTimings::recognition);
  r.eval = c2f::eval::evaluate(set.truth, det);
  if (check_threads) {  // the same database on one thread: the same detections, pose for pose, bit for bit
    params.num_threads = 1;
    const wf::SceneRecognizer one(db, params, index == "auto" ? wf::IndexFactory{} : wf::index_factory(index, 1));
    std::size_t equal = 0;
    for (std::size_t s = 0; s < set.files.size(); ++s) {
      const auto d1 = one.recognize(wf::Scene::load(set.files[s])).detections;
      bool same = d1.size() == r.detections[s].size();
      for (std::size_t i = 0; same && i < d1.size(); ++i)
        same = d1[i].name == r.detections[s][i].name && d1[i].T_scene_model == r.detections[s][i].T_scene_model;
      equal += same;
    }
    std::printf("threads: %s %s: %zu of %zu scenes give the same detections (bitwise poses) on 1 thread as on %zu\n",
                features.c_str(), r.index.c_str(), equal, set.files.size(),
                c2f::resolve_threads(std::size_t(std::max(0, o.threads))));
  }
  return r;
}

void print(const Options& o, const Run& r, const Run* base) {
  const auto& t = r.stage_means;
  std::printf(
      "%s %s stages [ms, mean per scene]: normals=%.1f keypoints=%.1f shot=%.1f sift=%.1f segmentation=%.1f "
      "coarse=%.1f fine=%.1f recognition=%.1f\n",
      r.features.c_str(), r.index.c_str(), t.normals, t.keypoints, t.shot, t.sift, t.segmentation, t.coarse, t.fine,
      t.recognition);
  std::printf("%s %s Table 1: TP=%zu FP=%zu FN=%zu precision=%.3f recall=%.3f\n", r.features.c_str(), r.index.c_str(),
              r.eval.tp, r.eval.fp, r.eval.fn, r.eval.precision, r.eval.recall);
  std::string index = r.index;
  std::replace(index.begin(), index.end(), ' ', '_');
  char line[640];
  int n = std::snprintf(line, sizeof line,
                        "willow_scale objects=%zu features=%s index=%s scenes=%zu p50_ms=%.0f p95_ms=%.0f "
                        "mean_ms=%.0f first_ms=%.0f load_ms=%.0f db_rss_mb=%.0f peak_mb=%.0f f1=%.3f",
                        o.objects, r.features.c_str(), index.c_str(), r.totals.size(), r.p50, r.p95, r.mean_ms,
                        r.first_ms, r.load_ms, r.rss_mb, r.peak_mb, r.eval.f1);
  if (base && base != &r && n > 0 && std::size_t(n) < sizeof line)
    std::snprintf(line + n, sizeof line - std::size_t(n), " p50_speedup=%.2f f1_vs_baseline=%+.3f",
                  r.p50 > 0 ? base->p50 / r.p50 : 0.0, r.eval.f1 - base->eval.f1);
  std::printf("%s\n", line);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  wf::keep_freed_memory();  // scene after scene: no fresh pages for every scene
  wf::quiet_pcl_console();
  CLI::App app{"willow_scale: recognition with a Willow-sized database (35 objects x 37 views), brute force beside"};
  Options o;
  app.add_option("--work", o.work, "folder of the rendered set and its databases (made once, then reused)");
  app.add_option("--objects", o.objects, "objects in the database")->check(CLI::Range(1, 200));
  app.add_option("--scenes", o.scenes, "scene layouts")->check(CLI::Range(1, 1000));
  app.add_option("--views", o.views, "viewpoints per layout")->check(CLI::Range(1, 64));
  app.add_option("--clutter", o.clutter, "pieces of clutter per scene besides the distractors");
  app.add_option("--min-per-scene", o.min_per_scene, "database objects per scene, at least")->check(CLI::Range(1, 12));
  app.add_option("--max-per-scene", o.max_per_scene, "database objects per scene, at most")->check(CLI::Range(1, 12));
  app.add_option("--max-scenes", o.max_scenes, "recognise at most this many scene views (0: all)");
  app.add_option("--seed", o.seed, "seed of the rendered set");
  app.add_option("--threads", o.threads, "threads of training and recognition (0: all cores)")
      ->check(CLI::Range(0, 256));
  app.add_option("--index", o.indices,
                 "merged indices to run, the baseline last: auto (the database's stored graph), brute_force, hnsw "
                 "(a graph built in the process)")
      ->check(CLI::IsMember({"auto", "brute_force", "hnsw"}));
  app.add_flag("--sift", o.sift, "also a database with SIFT beside SHOT-colour");
  app.add_flag("--check-threads", o.check_threads,
               "recognise every scene again on one thread with the first --index and count the scenes with "
               "bitwise-equal detections");
  CLI11_PARSE(app, argc, argv);
  try {
    c2f::detail::require(o.min_per_scene <= o.max_per_scene, "--min-per-scene ", o.min_per_scene,
                         " is over --max-per-scene ", o.max_per_scene);
    make_dataset(o);
    const SceneSet set = scene_set(o);
    std::vector<std::pair<std::string, std::string>> dbs = {{"shot_color", make_database(o, false)}};
    if (o.sift) {
      c2f::detail::require(wf::have_sift(), "--sift: this build has no OpenCV adapter");
      dbs.push_back({"shot_color+sift", make_database(o, true)});
    }
    std::printf("%zu scene views, %zu-%zu objects each, %zu pieces of clutter, VGA; threads %d\n", set.files.size(),
                o.min_per_scene, o.max_per_scene, o.clutter, o.threads);
    std::fflush(stdout);
    for (const auto& [features, db] : dbs) {
      std::vector<Run> runs;
      for (std::size_t i = 0; i < o.indices.size(); ++i)  // the thread check on the first index (the default)
        runs.push_back(run_configuration(o, db, features, o.indices[i], set, o.check_threads && i == 0));
      for (const auto& r : runs) print(o, r, &runs.back());
    }
    return 0;
  } catch (const c2f::invalid_argument& e) {
    std::fprintf(stderr, "willow_scale: %s\n", e.what());
    return 2;
  }
}
