#pragma once
/// @file
/// k-NN through any FAISS index built from a factory string ("IVF256,Flat", "IVF1024,PQ32",
/// "HNSW32,Flat", "Flat"): for databases that outgrow one machine's memory (compressed codes) or
/// that should be searched on a GPU. Target c2f::faiss.

#include <faiss/Index.h>
#include <faiss/IndexIVF.h>
#include <faiss/index_factory.h>

#include <algorithm>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// Parameters of FaissIndex.
struct FaissParams {
  std::string factory = "IVF256,Flat";  ///< faiss::index_factory description (metric L2)
  std::size_t nprobe = 16;              ///< inverted lists visited per query (IVF indices)
};

/// A FAISS index over a copy of N x D rows. Squared L2 distances; const queries are thread-safe.
class FaissIndex {
 public:
  using Params = FaissParams;

  FaissIndex() = default;

  /// Trains (when the index type needs it) on all rows and adds them.
  /// @throws c2f::invalid_argument on NaN/inf values, D == 0, or a factory string FAISS refuses
  explicit FaissIndex(DescriptorView data, const Params& params = {})
      : rows_(std::size_t(data.rows())), cols_(std::size_t(data.cols())), nprobe_(params.nprobe) {
    detail::require(cols_ > 0, "FaissIndex: data has zero columns");
    for (std::size_t i = 0; i < rows_; ++i)
      detail::require(detail::all_finite(data.row(Eigen::Index(i)).data(), cols_), "FaissIndex: data row ", i,
                      " has a NaN or infinite value");
    try {
      index_.reset(faiss::index_factory(int(cols_), params.factory.c_str(), faiss::METRIC_L2));
      if (rows_ == 0) return;
      if (!index_->is_trained) index_->train(faiss::Index::idx_t(rows_), data.data());
      index_->add(faiss::Index::idx_t(rows_), data.data());
    } catch (const std::exception& e) {
      detail::throw_invalid("FaissIndex: factory '", params.factory, "' on ", rows_, " x ", cols_, ": ", e.what());
    }
  }

  std::size_t size() const { return rows_; }
  std::size_t dim() const { return cols_; }

  std::size_t knn_search(const float* query, std::size_t k, std::size_t* out_indices, float* out_sq_dists) const {
    std::size_t found = 0;
    knn_search_batch(DescriptorView(query, 1, Eigen::Index(cols_)), k, out_indices, out_sq_dists, &found, 0);
    return found;
  }

  /// All queries in one FAISS call (FAISS parallelises over queries with OpenMP itself).
  void knn_search_batch(DescriptorView queries, std::size_t k, std::size_t* out_indices, float* out_sq_dists,
                        std::size_t* out_found, std::size_t /*num_threads*/) const {
    detail::require(k > 0, "FaissIndex::knn_search: k must be > 0");
    const std::size_t nq = std::size_t(queries.rows());
    std::fill_n(out_found, nq, 0);
    if (!index_ || rows_ == 0 || nq == 0) return;
    std::vector<faiss::Index::idx_t> labels(nq * k);
    faiss::SearchParametersIVF ivf;
    ivf.nprobe = nprobe_;
    const bool is_ivf = dynamic_cast<const faiss::IndexIVF*>(index_.get()) != nullptr;
    index_->search(faiss::Index::idx_t(nq), queries.data(), faiss::Index::idx_t(k), out_sq_dists, labels.data(),
                   is_ivf ? &ivf : nullptr);
    for (std::size_t q = 0; q < nq; ++q) {
      std::size_t n = 0;
      for (std::size_t j = 0; j < k && labels[q * k + j] >= 0; ++j, ++n)
        out_indices[q * k + j] = std::size_t(labels[q * k + j]);
      out_found[q] = n;
    }
  }

 private:
  std::size_t rows_ = 0, cols_ = 0, nprobe_ = 16;
  std::unique_ptr<faiss::Index> index_;
};

}  // namespace c2f
