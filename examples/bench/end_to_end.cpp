// end_to_end: c2f and the PCL baseline (PCL's correspondence-grouping tutorial looping over every
// model, bench/pcl_baseline.hpp) on the same scenes, in one process: time per stage and in total
// (median of --runs runs per scene, averaged over the scenes), accuracy (Table 1 of c2f evaluate), and
// peak memory. One line per data set:
//   end_to_end set=<name> models=<m> c2f_ms=<x> pcl_ms=<y> speedup=<y/x> c2f_f1=<a> pcl_f1=<b>
// Data sets: `--set milk` (../shared/data/milk: one model, one real Kinect scene, a reference pose) or
// `--set DIR`, a `c2f synth` folder (DIR/models, DIR/scenes with ground truth).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "bench/pcl_baseline.hpp"
#include "c2f/core/detail/timer.hpp"
#include "c2f/core/error.hpp"
#include "c2f/pcl/workflow.hpp"
#include "common/evaluate.hpp"
#include "common/index_factory.hpp"
#include "common/keep_memory.hpp"
#include "common/plot.hpp"
#include "common/process_memory.hpp"

namespace fs = std::filesystem;
namespace wf = c2f::workflow;
using c2f::bench::current_mb;
using c2f::bench::peak_mb;
using c2f::bench::reset_peak;
using c2f::detail::Clock;
using c2f::detail::ms_since;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// Per-stage times of one pipeline, one vector of runs per stage and scene.
struct StageTimes {
  std::vector<std::string> names;
  std::vector<std::vector<double>> runs;                     ///< [stage] -> this scene's runs
  std::map<std::string, std::vector<double>> scene_medians;  ///< stage -> one median per scene
  void start(const std::vector<std::string>& stage_names) {
    names = stage_names;
    runs.assign(names.size(), {});
  }
  void add(const std::vector<double>& t) {
    for (std::size_t i = 0; i < t.size(); ++i) runs[i].push_back(t[i]);
  }
  void finish_scene() {
    for (std::size_t i = 0; i < names.size(); ++i) scene_medians[names[i]].push_back(median(runs[i]));
    runs.assign(names.size(), {});
  }
  double mean_of(const std::string& stage) const {
    const auto& v = scene_medians.at(stage);
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0 : s / double(v.size());
  }
  std::string line() const {
    std::ostringstream o;
    for (const auto& n : names) o << " " << n << "=" << std::fixed << std::setprecision(1) << mean_of(n);
    return o.str();
  }
};

/// Detections (anything with `name` and `T_scene_model`) as c2f evaluate reads them.
template <class Detections>
c2f::eval::DetScene as_det(const std::string& scene, const Detections& detections) {
  c2f::eval::DetScene s;
  s.scene = scene;
  for (const auto& d : detections) s.detections.push_back({d.name, d.T_scene_model.template cast<double>(), 1.0});
  return s;
}

/// A PNG of time per scene against the number of models, from the end_to_end lines of `results_file`.
void write_plot(const std::string& results_file, const std::string& plot_file) {
  c2f::detail::require(!results_file.empty(), "--plot needs --append FILE (the lines to plot)");
  std::ifstream in(results_file);
  std::vector<std::pair<double, std::pair<double, double>>> pts;
  std::string l;
  while (std::getline(in, l)) {
    auto field = [&](const std::string& key) {
      const auto p = l.find(" " + key + "=");
      return p == std::string::npos ? std::nan("") : std::stod(l.substr(p + key.size() + 2));
    };
    pts.push_back({field("models"), {field("c2f_ms"), field("pcl_ms")}});
  }
  std::sort(pts.begin(), pts.end());
  c2f::plot::Series a{"c2f", {}, {}}, b{"PCL baseline", {}, {}};
  for (const auto& [m, t] : pts) a.x.push_back(m), a.y.push_back(t.first), b.x.push_back(m), b.y.push_back(t.second);
  const c2f::plot::Image img =
      c2f::plot::line_chart({a, b}, "time per scene view (median of runs)", "models in the database", "ms");
  wf::write_png(plot_file, img.rgb, img.width, img.height);
  std::printf("wrote %s\n", plot_file.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  c2f::workflow::keep_freed_memory();  // scene after scene: no fresh pages for every scene
  CLI::App app{"end_to_end: c2f against the PCL correspondence-grouping pipeline on the same scenes"};
  std::string set = "milk", data = "../shared/data", index = "brute_force", results_file, plot_file;
  std::size_t runs = 5, max_scenes = 0;
  wf::FeatureSettings fs;
  app.add_option("--set", set, "milk, or a `c2f synth` folder (models/, scenes/)");
  app.add_option("--data", data, "the shared data folder (for --set milk)");
  app.add_option("--runs", runs, "runs per scene and pipeline; the median is reported")->check(CLI::PositiveNumber);
  app.add_option("--scenes", max_scenes, "at most this many scene views of a synth set (0 = all)");
  app.add_option("--index", index, "c2f's merged index: brute_force or hnsw")
      ->check(CLI::IsMember({"brute_force", "hnsw"}));
  app.add_option("--model-keypoint-radius", fs.model_keypoint_radius, "[m], both pipelines");
  app.add_option("--scene-keypoint-radius", fs.scene_keypoint_radius, "[m], both pipelines");
  app.add_option("--shot-radius", fs.shot_radius, "SHOT support radius [m], both pipelines");
  app.add_option("--threads", fs.threads, "threads (0 = all cores)");
  float pcl_scene_radius = 0.03f;
  app.add_option("--pcl-scene-keypoint-radius", pcl_scene_radius,
                 "the baseline's scene sampling [m] (the tutorial's 0.03; at c2f's 0.01 its geometric consistency "
                 "gives hundreds of instances, each ICP'd onto the scene: minutes per scene)");
  app.add_option("--append", results_file, "append the set's line to this file (for --plot)");
  app.add_option("--plot", plot_file, "write a PNG of time per scene against models from the --append file");
  bool skip_pcl = false, plot_only = false;
  app.add_flag("--plot-only", plot_only, "only write --plot from the --append file");
  app.add_flag("--skip-pcl", skip_pcl, "c2f only (profiling)");
  CLI11_PARSE(app, argc, argv);
  try {
    if (plot_only) {
      write_plot(results_file, plot_file);
      return 0;
    }
    // models, scenes and ground truth
    std::vector<wf::ModelSource> sources;
    std::vector<std::string> scene_files;
    std::vector<c2f::eval::GtScene> truth;
    std::string set_name = set;
    if (set == "milk") {
      const fs::path dir = fs::path(data) / "milk";
      c2f::detail::require(fs::exists(dir / "milk_scene.pcd"), "--set milk: no ", (dir / "milk_scene.pcd").string(),
                           " (give --data)");
      sources.push_back({"milk_model", {{(dir / "milk_model.pcd").string(), Eigen::Matrix4f::Identity(), -1}}});
      scene_files.push_back((dir / "milk_scene.pcd").string());
      c2f::eval::GtObject g;
      g.object = "milk_model";
      g.T_scene_model = wf::read_pose((dir / "milk_reference_pose.txt").string()).cast<double>();
      truth.push_back({"milk_scene", {g}});
    } else {
      sources = wf::model_sources((fs::path(set) / "models").string());
      for (const auto& f : c2f::eval::json_files((fs::path(set) / "scenes").string(), "--set")) {
        const fs::path pcd = fs::path(f).replace_extension(".pcd");
        if (!fs::exists(pcd)) continue;
        scene_files.push_back(pcd.string());
        truth.push_back(c2f::eval::load_ground_truth(f));
        if (max_scenes && scene_files.size() == max_scenes) break;
      }
      set_name = fs::path(set).filename().string();
      if (set_name.empty()) set_name = fs::path(set).parent_path().filename().string();
    }
    c2f::detail::require(!scene_files.empty(), "no scene in '", set, "'");
    std::printf("set %s: %zu models, %zu scene(s), %zu run(s) each; c2f index %s\n", set_name.c_str(), sources.size(),
                scene_files.size(), runs, index.c_str());
    std::fflush(stdout);

    // c2f: train, build the merged index, recognise (memory measured before the baseline allocates)
    const double rss0 = current_mb();
    auto t0 = Clock::now();
    const c2f::TrainedModels trained = wf::train(sources, fs);
    const double train_s = ms_since(t0) / 1000;
    t0 = Clock::now();
    const wf::SceneRecognizer rec(trained, wf::scene_recognizer_defaults(), wf::index_factory(index));
    const double index_s = ms_since(t0) / 1000;
    std::size_t rows = 0;
    for (const auto& o : trained.objects)
      for (const auto& s : o.surfaces) rows += std::size_t(s.descriptors.rows());
    const double db_mb = current_mb() - rss0;
    std::printf("c2f: trained %zu models (%zu descriptors) in %.1f s, index built in %.1f s, database %.0f MB\n",
                trained.objects.size(), rows, train_s, index_s, db_mb);
    std::fflush(stdout);

    StageTimes c2f_t, pcl_t;
    const std::vector<std::string> c2f_stages = {"normals",      "keypoints",   "shot",
                                                 "segmentation", "recognition", "total"};
    const std::vector<std::string> pcl_stages = {"normals",  "keypoints", "shot",         "matching",
                                                 "grouping", "icp",       "verification", "total"};
    std::vector<c2f::eval::DetScene> c2f_det, pcl_det, pcl_hyp;
    const double before_scenes = current_mb();
    reset_peak();
    for (std::size_t s = 0; s < scene_files.size(); ++s) {
      const wf::Scene scene = wf::Scene::load(scene_files[s]);
      c2f_t.start(c2f_stages);
      wf::SceneResult last;
      for (std::size_t r = 0; r < runs; ++r) {
        last = rec.recognize(scene);
        const wf::SceneTimings& t = last.timings;
        c2f_t.add({t.normals, t.keypoints, t.shot, t.segmentation, t.recognition, t.total - t.load});
      }
      c2f_t.finish_scene();
      c2f_det.push_back(as_det(truth[s].scene, last.detections));
      std::fprintf(stderr, "  c2f  scene %zu/%zu %s: %.0f ms, %zu detections\n", s + 1, scene_files.size(),
                   truth[s].scene.c_str(), c2f_t.scene_medians["total"].back(), last.detections.size());
    }
    const double scene_peak_mb = peak_mb() - before_scenes;

    auto acc = [](const c2f::eval::EvalResult& e) {
      char b[256];
      std::snprintf(b, sizeof b, "TP=%zu FP=%zu FN=%zu precision=%.3f recall=%.3f t_mean_mm=%.2f r_mean_deg=%.2f", e.tp,
                    e.fp, e.fn, e.precision, e.recall, 1000 * e.mean(&c2f::eval::PoseErrors::translation),
                    e.mean(&c2f::eval::PoseErrors::rotation_deg));
      return std::string(b);
    };
    if (skip_pcl) {
      std::printf("c2f stages [ms]:%s\n", c2f_t.line().c_str());
      std::printf("c2f accuracy: %s\n", acc(c2f::eval::evaluate(truth, c2f_det)).c_str());
      return 0;
    }
    // the PCL baseline on the same scenes
    const double rss1 = current_mb();
    t0 = Clock::now();
    c2f::bench::BaselineParams bp;
    const wf::FeatureSettings resolved = rec.settings();  // the radii c2f trained with (derived when not given)
    bp.model_keypoint_radius = resolved.model_keypoint_radius;
    bp.scene_keypoint_radius = pcl_scene_radius;
    bp.shot_radius = resolved.shot_radius;
    bp.threads = fs.threads;
    const c2f::bench::PclBaseline pcl(sources, bp);
    std::printf("PCL baseline: %zu models (%zu descriptors, one KdTreeFLANN each) in %.1f s, %.0f MB\n",
                pcl.num_models(), pcl.num_descriptors(), ms_since(t0) / 1000, current_mb() - rss1);
    std::fflush(stdout);
    for (std::size_t s = 0; s < scene_files.size(); ++s) {
      const wf::Scene scene = wf::Scene::load(scene_files[s]);
      pcl_t.start(pcl_stages);
      c2f::bench::BaselineResult last;
      for (std::size_t r = 0; r < runs; ++r) {
        last = pcl.recognize(scene);
        const auto& t = last.timings;
        pcl_t.add({t.normals, t.keypoints, t.shot, t.matching, t.grouping, t.icp, t.verification, t.total});
      }
      pcl_t.finish_scene();
      pcl_det.push_back(as_det(truth[s].scene, last.detections));
      pcl_hyp.push_back(as_det(truth[s].scene, last.before_verification));
      std::fprintf(stderr, "  PCL  scene %zu/%zu %s: %.0f ms, %zu keypoints, %zu hypotheses, %zu detections\n", s + 1,
                   scene_files.size(), truth[s].scene.c_str(), pcl_t.scene_medians["total"].back(),
                   last.scene_keypoints, last.hypotheses, last.detections.size());
    }

    const c2f::eval::EvalResult ec = c2f::eval::evaluate(truth, c2f_det), ep = c2f::eval::evaluate(truth, pcl_det);
    std::printf("c2f stages [ms]:%s\n", c2f_t.line().c_str());
    std::printf("pcl stages [ms]:%s\n", pcl_t.line().c_str());
    std::printf("c2f accuracy: %s\n", acc(ec).c_str());
    std::printf("pcl accuracy: %s\n", acc(ep).c_str());
    std::printf("pcl accuracy before verification (every ICP'd instance): %s\n",
                acc(c2f::eval::evaluate(truth, pcl_hyp)).c_str());
    const std::size_t dim = std::size_t(trained.objects.front().surfaces.front().descriptors.cols());
    std::printf(
        "memory: c2f database %.0f MB (%zu descriptors x %zu floats = %.0f MB of rows), c2f per-scene peak %.0f MB\n",
        db_mb, rows, dim, double(rows) * double(dim) * 4 / 1e6, scene_peak_mb);
    const double cm = c2f_t.mean_of("total"), pm = pcl_t.mean_of("total");
    char line[512];
    std::snprintf(line, sizeof line,
                  "end_to_end set=%s models=%zu c2f_ms=%.1f pcl_ms=%.1f speedup=%.1f c2f_f1=%.3f pcl_f1=%.3f",
                  set_name.c_str(), sources.size(), cm, pm, cm > 0 ? pm / cm : 0.0, ec.f1, ep.f1);
    std::printf("%s\n", line);
    if (!results_file.empty()) std::ofstream(results_file, std::ios::app) << line << "\n";
    if (!plot_file.empty()) write_plot(results_file, plot_file);
    return 0;
  } catch (const c2f::invalid_argument& e) {
    std::fprintf(stderr, "end_to_end: %s\n", e.what());
    return 2;
  }
}
