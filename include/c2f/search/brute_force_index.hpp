#pragma once
/// @file
/// Exact brute-force k-nearest-neighbour index, fast in high dimensions: batches of queries are
/// compared with blocks of rows through one matrix product (||q||^2 + ||x||^2 - 2 q.x; in a program
/// built for generic x86-64, detail/row_dots.hpp's AVX-512 or AVX2 kernel instead of Eigen's SSE2 one),
/// the best candidates are then re-ranked with exact squared distances. It is the test oracle of c2f and
/// the right exact index for 128-352-D descriptors, where KD trees degrade to worse than a scan. Asked to
/// (BruteForceParams::quantized_ranking), it ranks non-negative rows by products of 7-bit codes instead
/// (detail/code_dots.hpp, AVX-512 VNNI: about 3x faster) and re-ranks more of the best exactly.

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/detail/code_dots.hpp"
#include "c2f/search/detail/row_dots.hpp"
#include "c2f/search/detail/topk.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// Parameters of BruteForceIndex.
struct BruteForceParams {
  std::size_t num_threads = 0;    ///< threads for batch search (0 = all cores); results never depend on it
  std::size_t query_block = 32;   ///< queries per matrix product (one parallel task)
  std::size_t data_block = 4096;  ///< indexed rows per matrix product
  std::size_t rerank_extra = 8;   ///< candidates kept beyond k from the product, then re-ranked exactly
  /// true: rank by products of 7-bit codes of the rows (one scale for all: code_max / their largest value) and of
  /// each query (its own scale), then re-rank the best k + quantized_rerank_extra by exact distances. A code's
  /// rounding reorders rows whose distances differ by some 1e-3 of the largest row's squared norm: the result
  /// differs from the exact one only where more than quantized_rerank_extra rows lie that close to the nearest.
  /// Used where the processor has AVX-512 VNNI and every row is >= 0 (histograms: SHOT, SIFT), for a batch whose
  /// every value is finite and >= 0; otherwise (decided per call) the float ranking.
  bool quantized_ranking = false;
  std::size_t quantized_rerank_extra = 32;
};

/// Exact k-NN by scanning every row. Holds a view of the data, which must outlive the index.
class BruteForceIndex {
 public:
  using Params = BruteForceParams;

  BruteForceIndex() = default;

  /// @param data N x D row-major rows to index (not copied: must outlive the index)
  /// @throws c2f::invalid_argument when a value is NaN or infinite, or D == 0 with N > 0
  explicit BruteForceIndex(DescriptorView data, const Params& params = {})
      : data_(data.data()), rows_(std::size_t(data.rows())), cols_(std::size_t(data.cols())), params_(params) {
    detail::require(rows_ == 0 || cols_ > 0, "BruteForceIndex: data has zero columns");
    detail::require(params_.query_block > 0 && params_.data_block > 0,
                    "BruteForceIndex: query_block and data_block must be > 0");
    sq_norms_.resize(Eigen::Index(rows_));
    for (std::size_t i = 0; i < rows_; ++i) {
      detail::require(detail::all_finite(row(i), cols_), "BruteForceIndex: data row ", i,
                      " has a NaN or infinite value");
      sq_norms_[Eigen::Index(i)] = vec(row(i)).squaredNorm();
    }
    if (params_.quantized_ranking) encode_rows();
  }

  std::size_t size() const { return rows_; }
  std::size_t dim() const { return cols_; }

  /// Exact k nearest rows of one query (dim() floats), ascending (sq_dist, index).
  /// @return the number written, min(k, size())
  std::size_t knn_search(const float* query, std::size_t k, std::size_t* out_indices, float* out_sq_dists) const {
    detail::require(k > 0, "BruteForceIndex::knn_search: k must be > 0");
    detail::TopK top(k);
    const auto q = vec(query);
    for (std::size_t i = 0; i < rows_; ++i) {
      const float d = (vec(row(i)) - q).squaredNorm();
      if (d <= top.worst()) top.push(d, i);
    }
    return write(top.sorted(), k, out_indices, out_sq_dists);
  }

  /// Batch search through matrix products; each block of queries is one task, so the result is the
  /// same whatever the thread count.
  void knn_search_batch(DescriptorView queries, std::size_t k, std::size_t* out_indices, float* out_sq_dists,
                        std::size_t* out_found, std::size_t num_threads) const {
    detail::require(k > 0, "BruteForceIndex::knn_search_batch: k must be > 0");
    detail::require(std::size_t(queries.cols()) == cols_, "BruteForceIndex::knn_search_batch: queries have dimension ",
                    queries.cols(), " but the index has ", cols_);
    const std::size_t nq = std::size_t(queries.rows());
    const std::size_t qb = params_.query_block;
    const std::size_t threads = num_threads != 0 ? num_threads : params_.num_threads;
    const bool coded = !codes_.empty() && detail::all_finite(queries.data(), nq * cols_) &&
                       detail::min_max(queries.data(), nq * cols_).first >= 0.0f;
    const std::size_t keep = k + (coded ? params_.quantized_rerank_extra : params_.rerank_extra);
    detail::parallel_for((nq + qb - 1) / qb, threads, [&](std::size_t task) {
      const std::size_t q0 = task * qb, nqb = std::min(qb, nq - q0);
      const Eigen::Map<const DescriptorMatrix> Q(queries.data() + q0 * cols_, Eigen::Index(nqb), Eigen::Index(cols_));
      std::vector<detail::TopK> tops(nqb, detail::TopK(keep));
      if (coded)
        rank_by_codes(Q, tops);
      else
        rank_by_products(Q, tops);
      for (std::size_t i = 0; i < nqb; ++i) {  // exact re-rank of the candidates
        const auto q = vec(Q.row(Eigen::Index(i)).data());
        detail::TopK exact(k);
        for (const auto& c : tops[i].sorted()) exact.push((vec(row(c.second)) - q).squaredNorm(), c.second);
        const std::size_t qi = q0 + i;
        out_found[qi] = write(exact.sorted(), k, out_indices + qi * k, out_sq_dists + qi * k);
      }
    });
  }

 private:
  using ConstVec = Eigen::Map<const Eigen::VectorXf>;
  using QueryBlock = Eigen::Map<const DescriptorMatrix>;
  ConstVec vec(const float* p) const { return ConstVec(p, Eigen::Index(cols_)); }
  const float* row(std::size_t i) const { return data_ + i * cols_; }

  /// Candidates of a block of queries by |q|^2 + |x|^2 - 2 q.x over float products.
  void rank_by_products(const QueryBlock& Q, std::vector<detail::TopK>& tops) const {
    const std::size_t nqb = std::size_t(Q.rows()), db = params_.data_block;
    const detail::RowDots dots = detail::row_dots_for_this_build();
    const Eigen::VectorXf q_norms = Q.rowwise().squaredNorm();
    Eigen::MatrixXf G;  // nqb x block, column-major: one column per indexed row
    for (std::size_t x0 = 0; x0 < rows_; x0 += db) {
      const std::size_t nxb = std::min(db, rows_ - x0);
      const Eigen::Map<const DescriptorMatrix> X(row(x0), Eigen::Index(nxb), Eigen::Index(cols_));
      G.resize(Eigen::Index(nqb), Eigen::Index(nxb));
      if (dots)  // the wider kernel where Eigen's product is SSE2 code (detail/row_dots.hpp)
        dots(Q.data(), nqb, X.data(), nxb, cols_, G.data());
      else
        G.noalias() = Q * X.transpose();
      for (std::size_t j = 0; j < nxb; ++j) {
        const float xn = sq_norms_[Eigen::Index(x0 + j)];
        const float* g = G.col(Eigen::Index(j)).data();
        for (std::size_t i = 0; i < nqb; ++i) {
          const float d = q_norms[Eigen::Index(i)] + xn - 2.f * g[i];
          if (d <= tops[i].worst()) tops[i].push(d, x0 + j);
        }
      }
    }
  }
  /// Candidates by |x|^2 - 2 q.x over the codes' products (|q|^2 is the same for every row of a query).
  void rank_by_codes(const QueryBlock& Q, std::vector<detail::TopK>& tops) const {
    const std::size_t nqb = std::size_t(Q.rows()), db = params_.data_block, bytes = detail::code_row_bytes(cols_);
    const detail::CodeDots dots = detail::code_dots_for_this_cpu();  // not null: the rows were coded
    std::vector<std::uint8_t> qc(nqb * bytes);
    std::vector<float> unscale(nqb);  // q.x = product / (query scale * row scale)
    for (std::size_t i = 0; i < nqb; ++i)
      unscale[i] =
          1.0f / (detail::encode_row(Q.row(Eigen::Index(i)).data(), cols_, qc.data() + i * bytes) * code_scale_);
    std::vector<std::int32_t> G;
    for (std::size_t x0 = 0; x0 < rows_; x0 += db) {
      const std::size_t nxb = std::min(db, rows_ - x0);
      G.resize(nqb * nxb);
      dots(qc.data(), nqb, codes_.data() + x0 * bytes, nxb, bytes, G.data());
      for (std::size_t j = 0; j < nxb; ++j) {
        const float xn = sq_norms_[Eigen::Index(x0 + j)];
        for (std::size_t i = 0; i < nqb; ++i) {
          const float d = xn - 2.f * unscale[i] * float(G[j * nqb + i]);
          if (d <= tops[i].worst()) tops[i].push(d, x0 + j);
        }
      }
    }
  }
  /// The rows' codes, all with one scale (code_max / the largest value), where the processor has the kernel and
  /// every value is >= 0; otherwise none (the float ranking).
  void encode_rows() {
    if (!detail::code_dots_for_this_cpu() || rows_ == 0) return;  // min_max runs AVX-512 code: only where VNNI runs
    const auto [lo, hi] = detail::min_max(data_, rows_ * cols_);
    if (lo < 0.0f) return;
    code_scale_ = detail::code_scale(hi);
    const std::size_t bytes = detail::code_row_bytes(cols_);
    codes_.resize(rows_ * bytes);
    for (std::size_t i = 0; i < rows_; ++i) detail::encode_row(row(i), cols_, code_scale_, codes_.data() + i * bytes);
  }

  static std::size_t write(const std::vector<std::pair<float, std::size_t>>& s, std::size_t k, std::size_t* idx,
                           float* sq) {
    const std::size_t n = std::min(k, s.size());
    for (std::size_t i = 0; i < n; ++i) {
      idx[i] = s[i].second;
      sq[i] = s[i].first;
    }
    return n;
  }

  const float* data_ = nullptr;
  std::size_t rows_ = 0, cols_ = 0;
  Params params_;
  Eigen::VectorXf sq_norms_;
  std::vector<std::uint8_t> codes_;  // quantized_ranking: code_row_bytes(cols_) per row; empty: float ranking
  float code_scale_ = 1.0f;
};

}  // namespace c2f
