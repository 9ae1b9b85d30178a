#include "index_factory.hpp"

#include "c2f/core/error.hpp"
#include "c2f/search/brute_force_index.hpp"
#ifdef C2F_HAVE_HNSWLIB
#include "c2f/hnswlib/hnsw_index.hpp"
#include "c2f/hnswlib/store_graphs.hpp"
#endif

namespace c2f::workflow {

bool have_hnsw() {
#ifdef C2F_HAVE_HNSWLIB
  return true;
#else
  return false;
#endif
}

namespace {
/// Refuses "hnsw" in a build without hnswlib.
void require_hnsw_if(const std::string& kind) {
  detail::require(kind != "hnsw" || have_hnsw(),
                  "index 'hnsw': this build has no hnswlib (install libhnswlib-dev and reconfigure)");
}
/// Refuses a kind this build cannot make, before any index is built.
void require_kind(const std::string& kind, bool with_auto) {
  detail::require(kind == "brute_force" || kind == "hnsw" || (with_auto && kind == "auto"), "unknown index '", kind,
                  with_auto ? "' (auto, brute_force or hnsw)" : "' (brute_force or hnsw)");
  require_hnsw_if(kind);
}
}  // namespace

AnyIndex make_descriptor_index(DescriptorView rows, const std::string& kind, std::size_t threads) {
  require_kind(kind, false);
#ifdef C2F_HAVE_HNSWLIB
  if (kind == "hnsw") {
    HnswParams p;
    p.build_threads = 0;  // all cores: the graph then depends on scheduling (its recall, not correctness)
    return AnyIndex(HnswIndex(rows, p), kind);
  }
#endif
  BruteForceParams p;
  p.num_threads = threads;
  return AnyIndex(BruteForceIndex(rows, p), kind);
}

std::function<AnyIndex(DescriptorView)> index_factory(const std::string& kind, std::size_t threads) {
  require_kind(kind, true);
  if (kind == "auto") return {};  // the database's own: its stored graph, else brute force
  return [kind, threads](DescriptorView rows) { return make_descriptor_index(rows, kind, threads); };
}

std::size_t primary_rows(const TrainedModels& models) {
  std::size_t n = 0;
  for (const TrainedObject& o : models.objects)
    for (const TrainedSurface& s : o.surfaces) n += std::size_t(s.descriptors.rows());
  return n;
}

bool store_graph_index(TrainedModels& models, const std::string& kind,
                       [[maybe_unused]] const std::function<void(const std::string&)>& log) {
  detail::require(kind == "auto" || kind == "hnsw" || kind == "none", "unknown stored index '", kind,
                  "' (auto, hnsw or none)");
  require_hnsw_if(kind);
  models.graphs.clear();
  if (kind == "none" || (kind == "auto" && (!have_hnsw() || primary_rows(models) < kAutoGraphRows))) return false;
#ifdef C2F_HAVE_HNSWLIB
  store_graphs(models, HnswParams{}, log);  // one build thread: the same database for the same models
  return true;
#else
  return false;
#endif
}

}  // namespace c2f::workflow
