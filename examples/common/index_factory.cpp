#include "index_factory.hpp"

#include "c2f/core/error.hpp"
#include "c2f/search/brute_force_index.hpp"
#ifdef C2F_HAVE_HNSWLIB
#include "c2f/hnswlib/hnsw_index.hpp"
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
/// Refuses a kind this build cannot make, before any index is built.
void require_kind(const std::string& kind) {
  detail::require(kind == "brute_force" || kind == "hnsw", "unknown index '", kind, "' (brute_force or hnsw)");
  detail::require(kind != "hnsw" || have_hnsw(),
                  "index 'hnsw': this build has no hnswlib (install libhnswlib-dev and reconfigure)");
}
}  // namespace

AnyIndex make_descriptor_index(DescriptorView rows, const std::string& kind, std::size_t threads) {
  require_kind(kind);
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
  require_kind(kind);
  return [kind, threads](DescriptorView rows) { return make_descriptor_index(rows, kind, threads); };
}

}  // namespace c2f::workflow
