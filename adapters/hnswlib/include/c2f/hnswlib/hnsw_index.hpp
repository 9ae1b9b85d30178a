#pragma once
/// @file
/// Approximate k-NN through an HNSW graph (hnswlib, Malkov & Yashunin 2018): the index for 128-352-D
/// descriptors, where exact KD trees are slower than a brute-force scan. Target c2f::hnswlib.
///
/// By default (`HnswParams::quantize`) hnswlib builds the graph over 8-bit codes of the rows, and the
/// graph is then frozen into c2f's compact read-only layout (c2f/search/detail/compact_graph.hpp) and searched by
/// c2f's code: codes in the beam search, exact float distances for the best candidates. With
/// `quantize = false` hnswlib builds and searches over the float rows.

#include <hnswlib/hnswlib.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "c2f/core/detail/huge_pages.hpp"
#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/detail/compact_graph.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// Parameters of HnswIndex.
struct HnswParams {
  std::size_t M = 16;  ///< graph degree (links per node above layer 0; 2M on layer 0)
  /// Candidate list size while building (quality of the graph): a higher one raises recall and LNBNN's top-1 on
  /// hundreds of thousands of rows for a longer build (docs/benchmarks.md has the figures for 200).
  std::size_t ef_construction = 200;
  std::size_t ef_search = 64;  ///< candidate list size per query (recall vs time), raised to k when smaller
  std::size_t seed = 100;      ///< seed of the level generator
  /// Build threads. 1 (the default) gives the same graph for the same seed and data; more threads
  /// build faster but the graph, and so the approximate neighbours, depend on thread scheduling.
  std::size_t build_threads = 1;
  /// Ask Linux for transparent huge pages for the graph's level-0 store (fewer TLB misses on graphs
  /// of hundreds of MB). Ignored elsewhere.
  bool huge_pages = true;
  /// Build and search over 8-bit codes of the rows (one scale for all values: the rows' min..max),
  /// in a compact copy of the graph, and return exact squared L2 for the best candidates
  /// (docs/concepts.md): faster per query than hnswlib's float search at the same recall, and faster to build
  /// (docs/benchmarks.md has the figures). false: hnswlib's float graph and search.
  bool quantize = true;
  /// quantize: how many candidates beyond k are re-ranked by exact distance.
  std::size_t rerank_extra = 8;
  /// quantize: >= 1 also ends a query's beam search when the nearest unexpanded candidate's squared
  /// code distance exceeds stop_ratio x that of the k-th nearest found (candidates are still kept
  /// up to ef); 0 (default) keeps the plain ef rule. Fewer distance computations where the k nearest
  /// stand apart from the rest; lower recall where they do not (docs/benchmarks.md).
  float stop_ratio = 0;
  /// quantize: candidate list size on layer 1 (hnswlib: 1, a greedy step); its nodes all start the
  /// base-layer search, so a query whose greedy path would end in the wrong cluster gets other starts.
  /// More starts raise recall for a little more time (docs/concepts.md has the figures).
  std::size_t ef_upper = 8;
  /// quantize: a bound on one query's work, as FLANN's `checks` (0: none). The base-layer search stops
  /// expanding once it has computed at least this many code distances (an expansion computes up to 2M)
  /// and found k rows, so a query's work stops growing with the index where the plain ef rule would need
  /// more. 600 is seldom reached at tens of thousands of rows and trades a little recall@1 for time at hundreds
  /// of thousands (docs/concepts.md has the figures). It does not follow ef_search: raise both together (or set
  /// 0) where recall matters more than time.
  std::size_t max_distances = 600;
};

/// HNSW graph over a copy of N x D rows (the index keeps its own copy; the view need not outlive it).
/// Queries are const and thread-safe.
class HnswIndex {
 public:
  using Params = HnswParams;

  HnswIndex() = default;
  HnswIndex(HnswIndex&& o) noexcept { *this = std::move(o); }
  /// A moved-from index is empty.
  HnswIndex& operator=(HnswIndex&& o) noexcept {
    if (this == &o) return *this;
    rows_ = std::exchange(o.rows_, 0);
    cols_ = o.cols_, quantize_ = o.quantize_, search_ = o.search_;
    compact_ = std::move(o.compact_);
    graph_ = std::move(o.graph_);  // before space_: a graph refers to its space
    space_ = std::move(o.space_);
    return *this;
  }

  /// @throws c2f::invalid_argument on NaN/inf values, D == 0, M < 2, ef_search == 0, stop_ratio in
  ///         (0, 1) or negative, or (quantize) D > 33025 or N >= 2^32 - 1
  explicit HnswIndex(DescriptorView data, const Params& params = {})
      : rows_(std::size_t(data.rows())), cols_(std::size_t(data.cols())), quantize_(params.quantize) {
    detail::require(rows_ == 0 || cols_ > 0, "HnswIndex: data has zero columns");
    detail::require(params.M >= 2, "HnswIndex: M must be >= 2");
    detail::require(params.ef_search > 0, "HnswIndex: ef_search must be > 0");
    detail::require(params.ef_upper > 0, "HnswIndex: ef_upper must be > 0");
    detail::require(rows_ < 0xFFFFFFFFull, "HnswIndex: at most 2^32 - 2 rows (hnswlib's ids are 32-bit), not ", rows_);
    detail::require(params.stop_ratio == 0 || params.stop_ratio >= 1,
                    "HnswIndex: stop_ratio must be 0 (off) or >= 1, not ", params.stop_ratio);
    detail::require(!params.quantize || cols_ <= 33025, "HnswIndex: quantize supports at most 33025 dimensions, not ",
                    cols_, " (set quantize = false)");
    for (std::size_t i = 0; i < rows_; ++i)
      detail::require(detail::all_finite(data.row(Eigen::Index(i)).data(), cols_), "HnswIndex: data row ", i,
                      " has a NaN or infinite value");
    search_.ef = params.ef_search;
    search_.rerank_extra = params.rerank_extra;
    search_.stop_ratio = params.stop_ratio;
    search_.ef_upper = params.ef_upper;
    search_.max_distances = params.max_distances;
    if (rows_ == 0) return;
    if (!quantize_) {
      space_ = std::make_unique<hnswlib::L2Space>(cols_);
      build(params, [&](std::size_t i) { return static_cast<const void*>(data.row(Eigen::Index(i)).data()); });
      graph_->setEf(params.ef_search);
      return;
    }
    const detail::CodeBook book = detail::CodeBook::fit(data.data(), rows_ * cols_);
    // Code rows padded to 4 bytes (zeros), so that hnswlib's per-node link lists stay 4-byte aligned.
    const std::size_t padded = (cols_ + 3) / 4 * 4;
    {
      std::vector<std::uint8_t> codes(rows_ * padded, 0);
      detail::parallel_for(rows_, params.build_threads, [&](std::size_t i) {
        book.encode(data.row(Eigen::Index(i)).data(), cols_, codes.data() + i * padded);
      });
      space_ = std::make_unique<CodeSpace>(cols_, padded);
      build(params, [&](std::size_t i) { return static_cast<const void*>(codes.data() + i * padded); });
    }  // hnswlib holds its own copy of the codes
    const auto& g = *graph_;
    detail::CompactGraphSource src;
    src.n = g.cur_element_count;
    src.dim = cols_;
    src.degree0 = g.maxM0_;
    src.degree = g.maxM_;
    src.entry = g.enterpoint_node_;
    src.max_level = g.maxlevel_;
    src.level = [&](std::uint32_t v) { return g.element_levels_[v]; };
    src.links = [&](std::uint32_t v, int level, std::size_t& count) {
      auto* l = level == 0 ? g.get_linklist0(v) : g.get_linklist(v, level);
      count = g.getListCount(l);
      return reinterpret_cast<const std::uint32_t*>(l + 1);
    };
    src.code = [&](std::uint32_t v) { return reinterpret_cast<const std::uint8_t*>(g.getDataByInternalId(v)); };
    src.row = [&](std::uint32_t v) { return std::size_t(g.getExternalLabel(v)); };
    compact_ = detail::CompactGraph(src, data, book, params.huge_pages);
    graph_.reset();  // the compact copy is all a search needs
    space_.reset();
  }

  std::size_t size() const { return rows_; }
  std::size_t dim() const { return cols_; }

  /// Approximate k nearest rows, ascending squared L2 (ties by index).
  std::size_t knn_search(const float* query, std::size_t k, std::size_t* out_indices, float* out_sq_dists) const {
    detail::require(k > 0, "HnswIndex::knn_search: k must be > 0");
    detail::require(detail::all_finite(query, cols_), "HnswIndex::knn_search: the query has a NaN or infinite value");
    if (quantize_) return compact_.knn_search(query, k, search_, out_indices, out_sq_dists);
    if (!graph_) return 0;
    auto heap = graph_->searchKnn(query, k);  // max-heap of (sq_dist, label)
    const std::size_t n = heap.size();
    for (std::size_t i = n; i-- > 0; heap.pop()) {
      out_sq_dists[i] = heap.top().first;
      out_indices[i] = std::size_t(heap.top().second);
    }
    return n;
  }

  /// Many queries at once (rows of the outputs: k each, padded by the caller). With quantize the
  /// queries are searched in an order that keeps the graph's nodes in cache; each query's result is
  /// the same as from knn_search().
  void knn_search_batch(DescriptorView queries, std::size_t k, std::size_t* out_indices, float* out_sq_dists,
                        std::size_t* out_found, std::size_t num_threads) const {
    detail::require(k > 0, "HnswIndex::knn_search_batch: k must be > 0");
    detail::require(queries.rows() == 0 || std::size_t(queries.cols()) == cols_,
                    "HnswIndex::knn_search_batch: queries have dimension ", queries.cols(), " but the index has ",
                    cols_);
    for (Eigen::Index q = 0; q < queries.rows(); ++q)
      detail::require(detail::all_finite(queries.row(q).data(), cols_), "HnswIndex::knn_search_batch: query ", q,
                      " has a NaN or infinite value");
    if (quantize_)
      return compact_.knn_search_batch(queries, k, search_, out_indices, out_sq_dists, out_found, num_threads);
    traits::loop_single_searches(
        queries, k, out_indices, out_sq_dists, out_found, num_threads,
        [&](const float* q, std::size_t* idx, float* sq) { return knn_search(q, k, idx, sq); });
  }

  /// The graph and its search parameters as bytes, for c2f::GraphIndex::load() over the same rows (a database
  /// stores them: TrainedModels::graphs), which then answers every query as this index does.
  /// With one build thread (the default) the same rows and parameters give the same bytes.
  /// @throws c2f::invalid_argument with quantize = false (hnswlib's float graph is not frozen into c2f's layout)
  std::vector<std::uint8_t> save() const {
    detail::require(quantize_, "HnswIndex::save: only the quantized graph (HnswParams::quantize) can be saved");
    return compact_.save(search_);
  }

  /// Sets the per-query candidate list size; not safe while other threads search. With quantize, a
  /// larger ef also needs a larger max_distances (set_max_distances) to search further.
  void set_ef_search(std::size_t ef) {
    detail::require(ef > 0, "HnswIndex::set_ef_search: ef must be > 0");
    search_.ef = ef;
    if (graph_) graph_->setEf(ef);
  }

  /// quantize: sets the most base-layer distances per query (HnswParams::max_distances, 0: no limit);
  /// not safe while other threads search.
  void set_max_distances(std::size_t n) { search_.max_distances = n; }

  /// quantize: sets the layer-1 candidate list size (HnswParams::ef_upper); not safe while other
  /// threads search.
  void set_ef_upper(std::size_t ef) {
    detail::require(ef > 0, "HnswIndex::set_ef_upper: ef must be > 0");
    search_.ef_upper = ef;
  }

 private:
  /// hnswlib space over 8-bit codes (rows of `bytes` >= dim, zero-padded): squared L2 of the codes,
  /// as a float (exact up to 2^24; ties beyond that only affect which links the build keeps).
  class CodeSpace : public hnswlib::SpaceInterface<float> {
   public:
    CodeSpace(std::size_t dim, std::size_t bytes) : dim_(dim), bytes_(bytes) {}
    std::size_t get_data_size() override { return bytes_; }
    hnswlib::DISTFUNC<float> get_dist_func() override { return &distance; }
    void* get_dist_func_param() override { return &dim_; }

   private:
    static float distance(const void* a, const void* b, const void* dim) {
      return float(detail::code_sq_dist(static_cast<const std::uint8_t*>(a), static_cast<const std::uint8_t*>(b),
                                        *static_cast<const std::size_t*>(dim)));
    }
    std::size_t dim_, bytes_;
  };

  template <class RowData>
  void build(const Params& params, RowData&& row_data) {
    graph_ = std::make_unique<hnswlib::HierarchicalNSW<float>>(space_.get(), rows_, params.M, params.ef_construction,
                                                               params.seed);
    if (params.huge_pages)
      detail::advise_huge_pages(graph_->data_level0_memory_, rows_ * graph_->size_data_per_element_);
    graph_->addPoint(row_data(0), 0);  // the entry point first, so parallel inserts have one
    detail::parallel_for(rows_ - 1, params.build_threads,
                         [&](std::size_t i) { graph_->addPoint(row_data(i + 1), i + 1); });
  }

  std::size_t rows_ = 0, cols_ = 0;
  bool quantize_ = true;
  detail::CompactGraph::SearchParams search_;
  detail::CompactGraph compact_;
  std::unique_ptr<hnswlib::SpaceInterface<float>> space_;
  std::unique_ptr<hnswlib::HierarchicalNSW<float>> graph_;
};

}  // namespace c2f
