#pragma once
/// @file
/// Descriptor matching of the fine stage (Section 3.2): each descriptor of a segment's sparse model is
/// paired with its nearest descriptor among a candidate's rows (through any index of the concept),
/// kept when closer than a threshold and, optionally, clearly closer than the second nearest
/// (Lowe's ratio test). The match-number check then rejects candidates with too few pairs.

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <limits>
#include <type_traits>
#include <vector>

#include "c2f/core/descriptors.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/feature_database.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// A pair of a scene keypoint and a model keypoint.
struct Correspondence {
  std::size_t query = 0;  ///< scene (segment) keypoint / descriptor index
  std::size_t model = 0;  ///< model keypoint: a database row
  float sq_dist = 0.0f;   ///< squared descriptor distance
};

/// Parameters of match_descriptors() and match_surfaces().
struct MatchParams {
  float max_sq_dist = std::numeric_limits<float>::infinity();  ///< pairs farther apart in descriptor space are dropped
  float ratio = 1.0f;           ///< keep when d1 < ratio * d2 (distances, not squared); 1 = no ratio test, in (0, 1]
  std::size_t min_matches = 5;  ///< the match-number check: fewer pairs reject the candidate
  std::size_t num_threads = 0;  ///< threads for the searches (0 = all cores)
  /// match_surfaces() with BruteForceIndex: rank a candidate's rows by products of 7-bit codes before the exact
  /// re-rank (BruteForceParams::quantized_ranking: about 3x faster on AVX-512 VNNI, the same pairs but where
  /// many rows lie about equally near).
  bool quantized_ranking = false;
};

/// Nearest row of `index` for every query, filtered by max_sq_dist and the ratio test.
/// @param row_ids maps index rows to the ids written to Correspondence::model (empty: the index row)
/// @return pairs ascending by query
/// @throws c2f::invalid_argument on a dimension mismatch or parameters out of range
template <class Index>
[[nodiscard]] std::vector<Correspondence> match_descriptors(DescriptorView queries, const Index& index,
                                                            const MatchParams& params = {},
                                                            const std::vector<std::size_t>& row_ids = {}) {
  detail::require(params.ratio > 0.0f && params.ratio <= 1.0f, "match_descriptors: ratio must be in (0, 1], got ",
                  params.ratio);
  detail::require(params.max_sq_dist > 0.0f, "match_descriptors: max_sq_dist must be > 0");
  detail::require(row_ids.empty() || row_ids.size() == traits::index_size(index), "match_descriptors: row_ids has ",
                  row_ids.size(), " entries but the index has ", traits::index_size(index), " rows");
  std::vector<Correspondence> out;
  if (queries.rows() == 0 || traits::index_size(index) == 0) return out;
  const bool ratio_test = params.ratio < 1.0f;
  const std::size_t k = ratio_test ? 2 : 1;
  const KnnResults knn = traits::knn_search_batch(index, queries, k, params.num_threads);
  const float r2 = params.ratio * params.ratio;
  for (std::size_t q = 0; q < knn.num_queries; ++q) {
    if (knn.found[q] == 0) continue;
    const float d1 = knn.sq_dists_of(q)[0];
    if (!(d1 <= params.max_sq_dist)) continue;
    if (ratio_test && knn.found[q] >= 2 && !(d1 < r2 * knn.sq_dists_of(q)[1])) continue;
    const std::size_t row = knn.indices_of(q)[0];
    out.push_back({q, row_ids.empty() ? row : row_ids[row], d1});
  }
  return out;
}

/// Matches a segment's descriptors against the rows of some surfaces of the database (the candidate
/// surfaces of one object), through an index of type MatchIndex built over those rows.
/// Correspondence::model is the database row.
template <class MatchIndex = BruteForceIndex, class DbIndex>
[[nodiscard]] std::vector<Correspondence> match_surfaces(const FeatureDatabase<DbIndex>& db, DescriptorView queries,
                                                         const std::vector<std::size_t>& surfaces,
                                                         const MatchParams& params = {}) {
  detail::require(std::size_t(queries.cols()) == db.dim() || queries.rows() == 0,
                  "match_surfaces: queries have dimension ", queries.cols(), " but the database has ", db.dim());
  std::size_t rows = 0;
  for (std::size_t s : surfaces) {
    detail::require(s < db.num_surfaces(), "match_surfaces: unknown surface ", s);
    rows += db.surface(s).count;
  }
  DescriptorMatrix m(Eigen::Index(rows), Eigen::Index(db.dim()));
  std::vector<std::size_t> ids;
  ids.reserve(rows);
  Eigen::Index r = 0;
  for (std::size_t s : surfaces) {
    const SurfaceInfo& info = db.surface(s);
    m.middleRows(r, Eigen::Index(info.count)) =
        db.descriptors().middleRows(Eigen::Index(info.first), Eigen::Index(info.count));
    for (std::size_t i = 0; i < info.count; ++i) ids.push_back(info.first + i);
    r += Eigen::Index(info.count);
  }
  if constexpr (std::is_same_v<MatchIndex, BruteForceIndex>) {
    BruteForceParams bp;
    bp.quantized_ranking = params.quantized_ranking;
    return match_descriptors(queries, BruteForceIndex(make_view(m), bp), params, ids);
  } else {
    return match_descriptors(queries, MatchIndex(make_view(m)), params, ids);
  }
}

/// The match-number check: true when there are enough pairs to go on.
inline bool passes_match_number(const std::vector<Correspondence>& matches, const MatchParams& params = {}) {
  return matches.size() >= std::max<std::size_t>(3, params.min_matches);
}

}  // namespace c2f
