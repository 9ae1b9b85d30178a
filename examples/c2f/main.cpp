// The c2f command-line tool. Subcommands so far:
//   c2f demo   the coarse stage end to end on data it generates itself: synthetic objects seen from
//              37 views, a merged database, then LNBNN + voting on cluttered segments of each object.
// (train / recognize / evaluate / synth / segment / build-model arrive with their stages.)
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>

#include "c2f/c2f.hpp"
#include "common/synthetic_features.hpp"
#ifdef C2F_HAVE_HNSWLIB
#include "c2f/hnswlib/hnsw_index.hpp"
#endif

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct DemoOptions {
  std::size_t objects = 20, segments = 3, descriptors = 300, threads = 0;
  float noise = 0.25f, clutter = 0.2f;
  std::uint64_t seed = 1;
  std::string index = "hnsw";
};

template <class Index, class Params>
int run_demo(const DemoOptions& opt, const Params& index_params) {
  auto t0 = Clock::now();
  c2f::examples::SyntheticFeatureParams wp;
  wp.num_objects = opt.objects;
  wp.seed = opt.seed;
  const c2f::examples::SyntheticFeatureWorld world(wp);
  std::printf("[1/3] generated %zu objects x %zu views, SHOT-sized %zu-D descriptors (%.1f s)\n", opt.objects,
              wp.surfaces_per_object, wp.dim, seconds_since(t0));
  std::fflush(stdout);

  t0 = Clock::now();
  c2f::FeatureDatabaseBuilder builder;
  c2f::examples::add_to_builder(world, builder);
  const auto db = builder.build<Index>(index_params);
  std::printf("[2/3] trained one merged %s index: %zu surfaces, %zu descriptors (%.1f s)\n", opt.index.c_str(),
              db.num_surfaces(), db.size(), seconds_since(t0));
  std::fflush(stdout);

  c2f::LnbnnParams lp;
  lp.num_threads = opt.threads;
  std::size_t right = 0, total = 0;
  double coarse_s = 0;
  std::printf("[3/3] coarse stage on %zu segments per object (%zu descriptors, %.0f%% clutter)\n", opt.segments,
              opt.descriptors, 100.0 * opt.clutter);
  for (std::size_t o = 0; o < opt.objects; ++o) {
    for (std::size_t s = 0; s < opt.segments; ++s, ++total) {
      const double view = 0.2 + 2.0 * double(s) + 0.1 * double(o);  // between and across training views
      const auto segment = world.query(o, view, opt.descriptors, opt.noise, opt.clutter, opt.seed * 7777 + total);
      t0 = Clock::now();
      const auto candidates = c2f::vote(c2f::lnbnn(db, segment, lp));
      coarse_s += seconds_since(t0);
      const bool ok = !candidates.empty() && candidates.front().object == o;
      right += ok;
      std::printf("  segment %3zu  truth %-10s  found %-10s votes %zu/%zu  runner-up %-10s %s\n", total,
                  world.objects()[o].name.c_str(),
                  candidates.empty() ? "-" : db.object_name(candidates.front().object).c_str(),
                  candidates.empty() ? 0 : candidates.front().votes, lp.t,
                  candidates.size() > 1 ? db.object_name(candidates[1].object).c_str() : "-", ok ? "" : "  <-- wrong");
    }
  }
  std::printf("coarse stage: true object ranked first in %zu of %zu segments (%.1f%%), %.2f ms per segment\n", right,
              total, 100.0 * double(right) / double(total), 1000.0 * coarse_s / double(total));
  return right == total ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"c2f: coarse-to-fine recognition of known objects in RGB-D scenes"};
  app.require_subcommand(1);
  DemoOptions opt;
  auto* demo = app.add_subcommand("demo", "run the coarse stage on synthetic feature models it generates");
  demo->add_option("--objects", opt.objects, "objects in the database")->check(CLI::Range(1, 1000));
  demo->add_option("--segments", opt.segments, "segments recognised per object")->check(CLI::Range(1, 100));
  demo->add_option("--descriptors", opt.descriptors, "descriptors per segment")->check(CLI::Range(1, 100000));
  demo->add_option("--clutter", opt.clutter, "share of clutter descriptors per segment")->check(CLI::Range(0.0, 0.95));
  demo->add_option("--index", opt.index, "merged index: hnsw or brute_force")
      ->check(CLI::IsMember({"hnsw", "brute_force"}));
  demo->add_option("--threads", opt.threads, "search threads (0 = all cores)");
  demo->add_option("--seed", opt.seed, "seed of the generated data");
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
