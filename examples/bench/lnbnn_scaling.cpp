// lnbnn_scaling: the coarse stage's cost against the number of objects, LNBNN over one merged index
// against NBNN over one index per object, on the same data in the same process.
// Data: M objects x 37 surfaces x ~100 SHOT-sized (352-D) descriptors clustered around a shared
// vocabulary (examples/common/synthetic_features.hpp); 300 query descriptors per query set
// (20% clutter). Prints, per index and M:
//   lnbnn_scaling index=<name> M=<m> lnbnn_ms=<x> nbnn_ms=<y> nbnn_over_lnbnn=<y/x> top1=<share>
// and for approximate indices, recall@1 against the exact index and time per query, and LNBNN's time
// right after an NBNN call (lnbnn_after_nbnn_ms).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <map>
#include <sstream>

#include "c2f/c2f.hpp"
#include "common/synthetic_features.hpp"
#ifdef C2F_HAVE_HNSWLIB
#include "c2f/hnswlib/hnsw_index.hpp"
#endif

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : (v[(v.size() - 1) / 2] + v[v.size() / 2]) / 2;
}

struct QuerySet {
  std::size_t object;
  c2f::DescriptorMatrix descriptors;
};

struct Options {
  std::vector<std::size_t> ms{1, 10, 35, 100, 200};
  std::vector<std::string> indices{"hnsw", "brute_force", "kdtree"};
  std::size_t query_sets = 10, kd_query_sets = 1, threads = 2, build_threads = 2, queries = 300;
  // HnswParams' defaults
  std::size_t hnsw_m = 16, ef_search = 64, ef_construction = 200, ef_upper = 8, max_distances = 600;
  float stop_ratio = 0;
  bool huge_pages = true;
  std::uint64_t seed = 1;
};

template <class Index, class Params>
void run_index(const std::string& name, const Params& params, const Options& opt,
               const c2f::examples::SyntheticFeatureWorld& world, std::size_t m, const std::vector<QuerySet>& sets,
               const c2f::KnnResults* exact_nn) {
  c2f::FeatureDatabaseBuilder builder;
  c2f::examples::add_to_builder(world, builder, m);
  auto t0 = Clock::now();
  const auto db = builder.build<Index>(params);
  const double build_ms = ms_since(t0);
  t0 = Clock::now();
  const c2f::Nbnn nbnn(db, [&](c2f::DescriptorView v) { return Index(v, params); });
  const double nbnn_build_ms = ms_since(t0);

  const bool kdtree = name == "kdtree";
  const std::size_t n_sets = kdtree ? std::min(opt.kd_query_sets, sets.size()) : sets.size();
  c2f::LnbnnParams lp;
  lp.num_threads = opt.threads;
  c2f::NbnnParams np;
  np.num_threads = opt.threads;
  // Each method's query sets back to back, as a pipeline runs one scene's segments, after one untimed
  // LNBNN call; then, for the approximate indices, LNBNN once more right after each NBNN call (detail
  // line: lnbnn_after_nbnn_ms). On the shared 2-core host of docs/benchmarks.md, LNBNN over a large
  // index right after ~1 s of full load (NBNN) took a median 1.6x longer than right after another
  // LNBNN call, so both are printed. The KD tree (exact, a minute per call at M=200) gets neither extra call.
  std::vector<double> lnbnn_ms, nbnn_ms, after_nbnn_ms;
  std::size_t lnbnn_top1 = 0, nbnn_top1 = 0;
  if (!kdtree && n_sets > 0) (void)c2f::lnbnn(db, sets[0].descriptors, lp);
  for (std::size_t i = 0; i < n_sets; ++i) {
    t0 = Clock::now();
    const auto cand = c2f::vote(c2f::lnbnn(db, sets[i].descriptors, lp));
    lnbnn_ms.push_back(ms_since(t0));
    lnbnn_top1 += !cand.empty() && cand.front().object == sets[i].object;
  }
  for (std::size_t i = 0; i < n_sets; ++i) {
    t0 = Clock::now();
    const auto ranked = nbnn.classify(sets[i].descriptors, np);
    nbnn_ms.push_back(ms_since(t0));
    nbnn_top1 += ranked.front().object == sets[i].object;
    if (!exact_nn) continue;
    t0 = Clock::now();
    (void)c2f::vote(c2f::lnbnn(db, sets[i].descriptors, lp));
    after_nbnn_ms.push_back(ms_since(t0));
  }
  const double l = median(lnbnn_ms), n = median(nbnn_ms);
  std::printf("lnbnn_scaling index=%s M=%zu lnbnn_ms=%.2f nbnn_ms=%.2f nbnn_over_lnbnn=%.1f top1=%.2f\n", name.c_str(),
              m, l, n, n / l, double(lnbnn_top1) / double(n_sets));
  std::printf("  detail index=%s M=%zu rows=%zu query_sets=%zu nbnn_top1=%.2f build_ms=%.0f nbnn_build_ms=%.0f",
              name.c_str(), m, db.size(), n_sets, double(nbnn_top1) / double(n_sets), build_ms, nbnn_build_ms);
  if (!after_nbnn_ms.empty()) std::printf(" lnbnn_after_nbnn_ms=%.2f", median(after_nbnn_ms));
  std::printf("\n");
  if (exact_nn) {  // recall@1 and time per query of the approximate index
    std::size_t hits = 0, total = 0;
    double ms = 0;
    for (std::size_t i = 0; i < n_sets; ++i) {
      t0 = Clock::now();
      const auto r = c2f::traits::knn_search_batch(db.index(), c2f::make_view(sets[i].descriptors), 1, 1);
      ms += ms_since(t0);
      for (std::size_t q = 0; q < r.num_queries; ++q, ++total) hits += r.indices[q] == exact_nn[i].indices[q];
    }
    std::printf("  knn index=%s M=%zu rows=%zu recall_at_1=%.3f ms_per_query_1thread=%.3f\n", name.c_str(), m,
                db.size(), double(hits) / double(total), ms / double(total));
  }
  std::fflush(stdout);
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(item);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  CLI::App app{"LNBNN vs NBNN scaling with the number of objects"};
  std::string ms = "1,10,35,100,200", indices = "hnsw,brute_force,kdtree";
  app.add_option("--m", ms, "comma-separated object counts");
  app.add_option(
      "--indices", indices,
      "comma-separated: hnsw (8-bit codes, compact graph), hnsw_float (hnswlib's float search), brute_force, "
      "kdtree");
  app.add_option("--query-sets", opt.query_sets, "query sets (segments) per M");
  app.add_option("--kd-query-sets", opt.kd_query_sets, "query sets for the (slow) KD tree");
  app.add_option("--threads", opt.threads, "search threads (0 = all cores)");
  app.add_option("--build-threads", opt.build_threads, "HNSW build threads");
  app.add_option("--ef-search", opt.ef_search, "HNSW ef at query time");
  app.add_option("--stop-ratio", opt.stop_ratio, "hnsw: HnswParams::stop_ratio (0 = the plain ef rule)");
  app.add_option("--hnsw-m", opt.hnsw_m, "HNSW graph degree M (2M links on the base layer)");
  app.add_option("--ef-construction", opt.ef_construction, "HNSW ef while building");
  app.add_option("--ef-upper", opt.ef_upper, "hnsw: HnswParams::ef_upper (layer-1 candidate list)");
  app.add_option("--max-distances", opt.max_distances, "hnsw: HnswParams::max_distances per query (0 = no limit)");
  app.add_option("--seed", opt.seed, "data seed");
  app.add_option("--huge-pages", opt.huge_pages, "HNSW: transparent huge pages for the graph (Linux)");
  CLI11_PARSE(app, argc, argv);
  opt.ms.clear();
  for (const auto& s : split(ms)) opt.ms.push_back(std::stoul(s));
  opt.indices = split(indices);

  c2f::examples::SyntheticFeatureParams wp;
  wp.num_objects = *std::max_element(opt.ms.begin(), opt.ms.end());
  wp.seed = opt.seed;
  auto t0 = Clock::now();
  const c2f::examples::SyntheticFeatureWorld world(wp);
  std::printf("# generated %zu objects x %zu surfaces, dim %zu, in %.1f s; threads=%zu\n", wp.num_objects,
              wp.surfaces_per_object, wp.dim, ms_since(t0) / 1000, opt.threads);

  for (const std::size_t m : opt.ms) {
    std::vector<QuerySet> sets;
    for (std::size_t i = 0; i < opt.query_sets; ++i) {
      const std::size_t o = (i * 7919 + 13) % m;
      sets.push_back({o, world.query(o, 0.37 + 1.3 * double(i), opt.queries, 0.25f, 0.2f, opt.seed * 1000 + i)});
    }
    // Exact 1-NN of every query, for the approximate indices' recall.
    std::vector<c2f::KnnResults> exact;
    {
      c2f::FeatureDatabaseBuilder b;
      c2f::examples::add_to_builder(world, b, m);
      const auto db = b.build<c2f::BruteForceIndex>();
      for (const auto& s : sets)
        exact.push_back(c2f::traits::knn_search_batch(db.index(), c2f::make_view(s.descriptors), 1, opt.threads));
    }
    for (const auto& name : opt.indices) {
      if (name == "brute_force") {
        c2f::BruteForceParams p;
        p.num_threads = opt.threads;
        run_index<c2f::BruteForceIndex>(name, p, opt, world, m, sets, nullptr);
      } else if (name == "kdtree") {
        run_index<c2f::KdTreeIndex>(name, c2f::KdTreeParams{}, opt, world, m, sets, nullptr);
      } else if (name == "hnsw" || name == "hnsw_float") {
#ifdef C2F_HAVE_HNSWLIB
        c2f::HnswParams p;
        p.build_threads = opt.build_threads;
        p.ef_search = opt.ef_search;
        p.huge_pages = opt.huge_pages;
        p.quantize = name == "hnsw";
        p.stop_ratio = opt.stop_ratio;
        p.ef_construction = opt.ef_construction;
        p.M = opt.hnsw_m;
        p.ef_upper = opt.ef_upper;
        p.max_distances = opt.max_distances;
        run_index<c2f::HnswIndex>(name, p, opt, world, m, sets, exact.data());
#else
        std::printf("# hnsw: not built (libhnswlib-dev not found)\n");
#endif
      } else {
        std::fprintf(stderr, "unknown index '%s'\n", name.c_str());
        return 2;
      }
    }
  }
  return 0;
}
