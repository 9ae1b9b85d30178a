// The c2f command-line tool. Subcommands so far:
//   c2f demo   the whole pipeline on data it generates itself: synthetic objects (boxes, cylinders)
//              with descriptors and training views, a merged database, then coarse + fine +
//              validation on cluttered, occluded scenes, scored against their ground truth.
// (train / recognize / evaluate / synth / segment / build-model arrive with their stages.)
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <random>

#include "c2f/c2f.hpp"
#include "common/synthetic_scene.hpp"
#ifdef C2F_HAVE_HNSWLIB
#include "c2f/hnswlib/hnsw_index.hpp"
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
  CLI11_PARSE(app, argc, argv);

  try {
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
  }
  return 0;
}
