#pragma once
/// @file
/// The index concept: how c2f asks any nearest-neighbour index for the k nearest rows.
///
/// An index type I is usable when `c2f::traits::index_traits<I>` provides
///   static std::size_t size(const I&);   // number of indexed rows
///   static std::size_t dim(const I&);    // floats per row
///   static std::size_t knn_search(const I&, const float* query, std::size_t k,
///                                 std::size_t* out_indices, float* out_sq_dists);
/// returning how many neighbours were written (<= k), in ascending squared L2 distance.
/// `const` calls must be safe to make from several threads at once.
/// A type with members of those names (size(), dim(), knn_search(...) const) gets the traits
/// for free; any other type can specialise index_traits. An optional
///   static void knn_search_batch(const I&, DescriptorView queries, std::size_t k,
///                                std::size_t* out_indices, float* out_sq_dists,
///                                std::size_t* out_found, std::size_t num_threads);
/// (or a member of that name) answers many queries at once; otherwise c2f loops in parallel. An optional
///   std::size_t nearest_within(const float* query, float max_sq, std::size_t* out_index, float* out_sq_dist) const;
/// answers "the nearest row within sqrt(max_sq)" (see traits::nearest_within); otherwise knn_search(k = 1) does.
///
/// Construction. Recognizer<DbIndex, PointIndex, MatchIndex> builds two of its indices itself, so PointIndex and
/// MatchIndex also need a constructor from the rows they index (a view: the rows outlive the index):
///   explicit I(DescriptorView rows);  // N x D row-major floats
/// PointIndex indexes 3-D points (`IndexedCloud<I>`, search/indexed_cloud.hpp: an N x 3 view of the model's and
/// each segment's points); MatchIndex a candidate's descriptor rows in the fine stage (match_surfaces(),
/// recognition/matching.hpp). DbIndex, the merged index of every trained surface, is built by the factory given
/// to FeatureDatabaseBuilder::build, so it needs no such constructor (examples/03_custom_index.cpp plugs one in).

#include <algorithm>
#include <cstddef>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"

namespace c2f {

/// k nearest neighbours of many queries, row q at [q*k, q*k + found[q]); the rest of each row is
/// padded with invalid_index and +inf.
struct KnnResults {
  std::size_t k = 0;                 ///< neighbours requested per query
  std::size_t num_queries = 0;       ///< number of queries
  std::vector<std::size_t> indices;  ///< num_queries * k row indices into the index
  std::vector<float> sq_dists;       ///< num_queries * k squared L2 distances, ascending per query
  std::vector<std::size_t> found;    ///< neighbours found per query (<= k)

  const std::size_t* indices_of(std::size_t q) const { return indices.data() + q * k; }
  const float* sq_dists_of(std::size_t q) const { return sq_dists.data() + q * k; }
};

namespace traits {

namespace detail {
template <class I, class = void>
struct has_member_knn : std::false_type {};
template <class I>
struct has_member_knn<
    I, std::void_t<decltype(std::declval<const I&>().knn_search(std::declval<const float*>(), std::size_t{},
                                                                std::declval<std::size_t*>(), std::declval<float*>())),
                   decltype(std::declval<const I&>().size()), decltype(std::declval<const I&>().dim())>>
    : std::true_type {};

template <class I, class = void>
struct has_member_batch : std::false_type {};
template <class I>
struct has_member_batch<I, std::void_t<decltype(std::declval<const I&>().knn_search_batch(
                               std::declval<DescriptorView>(), std::size_t{}, std::declval<std::size_t*>(),
                               std::declval<float*>(), std::declval<std::size_t*>(), std::size_t{}))>>
    : std::true_type {};

template <class I, class = void>
struct has_member_nearest_within : std::false_type {};
template <class I>
struct has_member_nearest_within<
    I, std::void_t<decltype(std::declval<const I&>().nearest_within(
           std::declval<const float*>(), float{}, std::declval<std::size_t*>(), std::declval<float*>()))>>
    : std::true_type {};
}  // namespace detail

/// Primary template: forwards to members when the type has them; specialise it otherwise.
template <class Index, class Enable = void>
struct index_traits;

template <class Index>
struct index_traits<Index, std::enable_if_t<detail::has_member_knn<Index>::value>> {
  static std::size_t size(const Index& i) { return static_cast<std::size_t>(i.size()); }
  static std::size_t dim(const Index& i) { return static_cast<std::size_t>(i.dim()); }
  static std::size_t knn_search(const Index& i, const float* query, std::size_t k, std::size_t* out_indices,
                                float* out_sq_dists) {
    return i.knn_search(query, k, out_indices, out_sq_dists);
  }
};

template <class I, class = void>
struct is_index : std::false_type {};
template <class I>
struct is_index<I, std::void_t<decltype(index_traits<I>::size(std::declval<const I&>())),
                               decltype(index_traits<I>::dim(std::declval<const I&>())),
                               decltype(index_traits<I>::knn_search(
                                   std::declval<const I&>(), std::declval<const float*>(), std::size_t{},
                                   std::declval<std::size_t*>(), std::declval<float*>()))>> : std::true_type {};
/// True when I satisfies the index concept.
template <class I>
inline constexpr bool is_index_v = is_index<I>::value;

template <class I, class = void>
struct traits_have_batch : std::false_type {};
template <class I>
struct traits_have_batch<
    I, std::void_t<decltype(index_traits<I>::knn_search_batch(
           std::declval<const I&>(), std::declval<DescriptorView>(), std::size_t{}, std::declval<std::size_t*>(),
           std::declval<float*>(), std::declval<std::size_t*>(), std::size_t{}))>> : std::true_type {};

#define C2F_STATIC_ASSERT_INDEX(I)                                                                     \
  static_assert(::c2f::traits::is_index_v<I>,                                                          \
                "c2f: this type is not an index: give it size(), dim() and "                           \
                "knn_search(const float*, size_t k, size_t* out_indices, float* out_sq_dists) const, " \
                "or specialise c2f::traits::index_traits")

/// Number of rows in the index.
template <class Index>
std::size_t index_size(const Index& index) {
  C2F_STATIC_ASSERT_INDEX(Index);
  return index_traits<Index>::size(index);
}

/// Floats per row of the index.
template <class Index>
std::size_t index_dim(const Index& index) {
  C2F_STATIC_ASSERT_INDEX(Index);
  return index_traits<Index>::dim(index);
}

/// The k nearest rows to `query` (index_dim floats), ascending squared L2.
/// @return how many were written to out_indices / out_sq_dists (<= k).
template <class Index>
std::size_t knn_search(const Index& index, const float* query, std::size_t k, std::size_t* out_indices,
                       float* out_sq_dists) {
  C2F_STATIC_ASSERT_INDEX(Index);
  return index_traits<Index>::knn_search(index, query, k, out_indices, out_sq_dists);
}

/// The nearest row to `query` when its squared distance is below `max_sq` (ICP's pairs, the verifier's
/// inliers). An index with a member nearest_within(query, max_sq, out_index, out_sq_dist) -> std::size_t
/// (KdTreeIndex) prunes with the bound, so that a query with nothing near returns early; any other
/// index gives its nearest row, kept only when it is within the bound. The row found is the same
/// either way.
/// @return 1 when a row within the bound was written to out_index / out_sq_dist, 0 otherwise
template <class Index>
std::size_t nearest_within(const Index& index, const float* query, float max_sq, std::size_t* out_index,
                           float* out_sq_dist) {
  C2F_STATIC_ASSERT_INDEX(Index);
  if constexpr (detail::has_member_nearest_within<Index>::value) {
    return index.nearest_within(query, max_sq, out_index, out_sq_dist);
  } else {
    std::size_t idx = 0;
    float sq = 0.0f;
    if (index_traits<Index>::knn_search(index, query, 1, &idx, &sq) == 0 || !(sq < max_sq)) return 0;
    *out_index = idx;
    *out_sq_dist = sq;
    return 1;
  }
}

/// A parallel loop of single searches `search(query, out_indices, out_sq_dists) -> found` over the
/// rows of `queries` in fixed blocks of 16 (the results do not depend on the thread count).
template <class Search>
void loop_single_searches(DescriptorView queries, std::size_t k, std::size_t* out_indices, float* out_sq_dists,
                          std::size_t* out_found, std::size_t num_threads, Search&& search) {
  const std::size_t n = static_cast<std::size_t>(queries.rows()), block = 16;
  ::c2f::detail::parallel_for((n + block - 1) / block, num_threads, [&](std::size_t t) {
    const std::size_t end = std::min(n, (t + 1) * block);
    for (std::size_t q = t * block; q < end; ++q)
      out_found[q] = search(queries.row(Eigen::Index(q)).data(), out_indices + q * k, out_sq_dists + q * k);
  });
}

/// The batch search into the caller's arrays (queries x k, padded by the caller; `found` one per query),
/// with the index's own batch search when it has one and a parallel loop over single searches
/// otherwise. Arguments are not checked: knn_search_batch() checks them.
template <class Index>
void knn_search_batch_into(const Index& index, DescriptorView queries, std::size_t k, std::size_t* out_indices,
                           float* out_sq_dists, std::size_t* out_found, std::size_t num_threads) {
  if constexpr (traits_have_batch<Index>::value) {
    index_traits<Index>::knn_search_batch(index, queries, k, out_indices, out_sq_dists, out_found, num_threads);
  } else if constexpr (detail::has_member_batch<Index>::value) {
    index.knn_search_batch(queries, k, out_indices, out_sq_dists, out_found, num_threads);
  } else {
    loop_single_searches(queries, k, out_indices, out_sq_dists, out_found, num_threads,
                         [&](const float* q, std::size_t* idx, float* sq) {
                           return index_traits<Index>::knn_search(index, q, k, idx, sq);
                         });
  }
}

/// The k nearest rows to every row of `queries`, using the index's batch search when it has one
/// and a parallel loop over single searches otherwise.
/// @throws c2f::invalid_argument when k == 0 or the query dimension differs from the index's.
template <class Index>
[[nodiscard]] KnnResults knn_search_batch(const Index& index, DescriptorView queries, std::size_t k,
                                          std::size_t num_threads = 0) {
  C2F_STATIC_ASSERT_INDEX(Index);
  ::c2f::detail::require(k > 0, "knn_search_batch: k must be > 0");
  ::c2f::detail::require(static_cast<std::size_t>(queries.cols()) == index_dim(index),
                         "knn_search_batch: queries have dimension ", queries.cols(), " but the index has ",
                         index_dim(index));
  KnnResults r;
  r.k = k;
  r.num_queries = static_cast<std::size_t>(queries.rows());
  r.indices.assign(r.num_queries * k, invalid_index);
  r.sq_dists.assign(r.num_queries * k, std::numeric_limits<float>::infinity());
  r.found.assign(r.num_queries, 0);
  if (r.num_queries == 0) return r;
  knn_search_batch_into(index, queries, k, r.indices.data(), r.sq_dists.data(), r.found.data(), num_threads);
  return r;
}

}  // namespace traits
}  // namespace c2f
