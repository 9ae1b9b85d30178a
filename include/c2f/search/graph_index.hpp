#pragma once
/// @file
/// GraphIndex: an HNSW graph that was built once (c2f::HnswIndex, target c2f::hnswlib) and saved as bytes,
/// loaded and searched without hnswlib. A database file stores it beside the rows (c2f/io/database_file.hpp,
/// TrainedModels::graphs), so a process that recognises does not build the graph again: loading checks and
/// copies the bytes, where building takes minutes at some 10^5 rows.
///
/// The bytes hold the graph's links, its 8-bit code book and the search parameters it was built with, not the
/// float rows: load() takes the same rows (the database's) and makes the codes again from them, so that a loaded
/// index answers every query as the HnswIndex that saved it did. Bytes from a file are not trusted: every id,
/// count and layer is checked before the graph is searched.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/detail/compact_graph.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// A loaded HNSW graph over N x D rows (see the file comment). Queries are const and thread-safe.
class GraphIndex {
 public:
  GraphIndex() = default;

  /// The graph of HnswIndex::save() over `rows`, the rows it was built over in the same order. The index keeps a
  /// view of them, not a copy: they must outlive it and stay in place, as a FeatureDatabase keeps its rows for
  /// the index it builds (FeatureDatabaseBuilder::build). `what` names the source in errors (e.g. the database).
  /// @param huge_pages ask Linux for transparent huge pages for the graph's node blocks (HnswParams::huge_pages)
  /// @param num_threads threads that make the rows' 8-bit codes (0 = all cores); the same index on any number
  /// @throws c2f::invalid_argument on bytes that are not such a graph, are truncated or corrupt, or are of other
  ///         rows (another count or dimension: "train again")
  static GraphIndex load(const std::vector<std::uint8_t>& bytes, DescriptorView rows, const std::string& what,
                         bool huge_pages = true, std::size_t num_threads = 1) {
    GraphIndex g;
    g.graph_ = detail::CompactGraph::load(bytes.data(), bytes.size(), rows, g.search_, huge_pages, what, num_threads);
    return g;
  }

  std::size_t size() const { return graph_.size(); }
  std::size_t dim() const { return graph_.dim(); }

  /// Approximate k nearest rows, ascending squared L2 (ties by index).
  std::size_t knn_search(const float* query, std::size_t k, std::size_t* out_indices, float* out_sq_dists) const {
    detail::require(k > 0, "GraphIndex::knn_search: k must be > 0");
    detail::require(detail::all_finite(query, dim()), "GraphIndex::knn_search: the query has a NaN or infinite value");
    return graph_.knn_search(query, k, search_, out_indices, out_sq_dists);
  }
  /// Many queries at once (as HnswIndex::knn_search_batch).
  void knn_search_batch(DescriptorView queries, std::size_t k, std::size_t* out_indices, float* out_sq_dists,
                        std::size_t* out_found, std::size_t num_threads) const {
    detail::require(k > 0, "GraphIndex::knn_search_batch: k must be > 0");
    detail::require(queries.rows() == 0 || std::size_t(queries.cols()) == dim(),
                    "GraphIndex::knn_search_batch: queries have dimension ", queries.cols(), " but the index has ",
                    dim());
    for (Eigen::Index q = 0; q < queries.rows(); ++q)
      detail::require(detail::all_finite(queries.row(q).data(), dim()), "GraphIndex::knn_search_batch: query ", q,
                      " has a NaN or infinite value");
    graph_.knn_search_batch(queries, k, search_, out_indices, out_sq_dists, out_found, num_threads);
  }

  /// The search parameters the graph was saved with (HnswParams' ef_search, rerank_extra, ef_upper,
  /// max_distances, stop_ratio); set them before searching, not while other threads search.
  detail::CompactGraph::SearchParams& search_params() { return search_; }
  const detail::CompactGraph::SearchParams& search_params() const { return search_; }

 private:
  detail::CompactGraph graph_;
  detail::CompactGraph::SearchParams search_;
};

}  // namespace c2f
