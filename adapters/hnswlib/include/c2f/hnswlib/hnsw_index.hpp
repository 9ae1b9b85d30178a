#pragma once
/// @file
/// Approximate k-NN through an HNSW graph (hnswlib, Malkov & Yashunin 2018): the index for 128-352-D
/// descriptors, where exact KD trees are slower than a brute-force scan. Target c2f::hnswlib.

#include <hnswlib/hnswlib.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// Parameters of HnswIndex.
struct HnswParams {
  std::size_t M = 16;                 ///< graph degree (links per node above layer 0; 2M on layer 0)
  std::size_t ef_construction = 100;  ///< candidate list size while building (quality of the graph)
  std::size_t ef_search = 64;         ///< candidate list size per query (recall vs time), raised to k when smaller
  std::size_t seed = 100;             ///< seed of the level generator
  /// Build threads. 1 (the default) gives the same graph for the same seed and data; more threads
  /// build faster but the graph, and so the approximate neighbours, depend on thread scheduling.
  std::size_t build_threads = 1;
  /// Ask Linux for transparent huge pages for the graph's level-0 store (fewer TLB misses on graphs
  /// of hundreds of MB). Ignored elsewhere.
  bool huge_pages = true;
};

/// HNSW graph over a copy of N x D rows (hnswlib stores its own copy; the view need not outlive it).
/// Queries are const and thread-safe.
class HnswIndex {
 public:
  using Params = HnswParams;

  HnswIndex() = default;

  /// @throws c2f::invalid_argument on NaN/inf values, D == 0, M < 2 or ef_search == 0
  explicit HnswIndex(DescriptorView data, const Params& params = {})
      : rows_(std::size_t(data.rows())), cols_(std::size_t(data.cols())) {
    detail::require(rows_ == 0 || cols_ > 0, "HnswIndex: data has zero columns");
    detail::require(params.M >= 2, "HnswIndex: M must be >= 2");
    detail::require(params.ef_search > 0, "HnswIndex: ef_search must be > 0");
    for (std::size_t i = 0; i < rows_; ++i)
      detail::require(detail::all_finite(data.row(Eigen::Index(i)).data(), cols_), "HnswIndex: data row ", i,
                      " has a NaN or infinite value");
    if (rows_ == 0) return;
    space_ = std::make_unique<hnswlib::L2Space>(cols_);
    graph_ = std::make_unique<hnswlib::HierarchicalNSW<float>>(space_.get(), rows_, params.M, params.ef_construction,
                                                               params.seed);
    graph_->setEf(params.ef_search);
    if (params.huge_pages) advise_huge_pages(graph_->data_level0_memory_, rows_ * graph_->size_data_per_element_);
    graph_->addPoint(data.row(0).data(), 0);  // the entry point first, so parallel inserts have one
    detail::parallel_for(rows_ - 1, params.build_threads,
                         [&](std::size_t i) { graph_->addPoint(data.row(Eigen::Index(i + 1)).data(), i + 1); });
  }

  std::size_t size() const { return rows_; }
  std::size_t dim() const { return cols_; }

  /// Approximate k nearest rows, ascending squared L2 (ties by index).
  std::size_t knn_search(const float* query, std::size_t k, std::size_t* out_indices, float* out_sq_dists) const {
    detail::require(k > 0, "HnswIndex::knn_search: k must be > 0");
    if (!graph_) return 0;
    auto heap = graph_->searchKnn(query, k);  // max-heap of (sq_dist, label)
    const std::size_t n = heap.size();
    for (std::size_t i = n; i-- > 0; heap.pop()) {
      out_sq_dists[i] = heap.top().first;
      out_indices[i] = std::size_t(heap.top().second);
    }
    return n;
  }

  /// Sets the per-query candidate list size; not safe while other threads search.
  void set_ef_search(std::size_t ef) {
    detail::require(ef > 0, "HnswIndex::set_ef_search: ef must be > 0");
    if (graph_) graph_->setEf(ef);
  }

 private:
  static void advise_huge_pages([[maybe_unused]] void* p, [[maybe_unused]] std::size_t len) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    const auto begin = reinterpret_cast<std::uintptr_t>(p), page = std::uintptr_t(4096);
    const std::uintptr_t first = (begin + page - 1) & ~(page - 1), end = begin + len;
    if (end > first)
      madvise(reinterpret_cast<void*>(first), end - first, MADV_HUGEPAGE);  // a hint: failure is harmless
#endif
  }

  std::size_t rows_ = 0, cols_ = 0;
  std::unique_ptr<hnswlib::L2Space> space_;
  std::unique_ptr<hnswlib::HierarchicalNSW<float>> graph_;
};

}  // namespace c2f
