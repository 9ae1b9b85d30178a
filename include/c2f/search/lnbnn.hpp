#pragma once
/// @file
/// Local Naive Bayes Nearest Neighbour (McCann & Lowe, CVPR 2012) over the merged index, as
/// Algorithm 1 of "A Fast 3D Object Recognition Pipeline in Cluttered and Occluded Scenes":
/// for each query descriptor take its r+1 nearest neighbours; dist_0 is the squared distance to the
/// (r+1)-th; for each surface among the first r, its nearest occurrence only adds
/// ||f - f_NN(surface)||^2 - dist_0 (<= 0) to that surface's score; sort ascending, keep the first t.
/// One search per query descriptor whatever the number of objects: O(N log(M S L)) instead of
/// NBNN's O(M S N log L).

#include <algorithm>
#include <cstddef>
#include <vector>

#include "c2f/core/descriptors.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/traits.hpp"
#include "c2f/search/feature_database.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// Parameters of lnbnn().
struct LnbnnParams {
  std::size_t r = 10;           ///< neighbours that score per query descriptor; r+1 are retrieved
  std::size_t t = 10;           ///< candidate surfaces kept (the top t of the ascending scores)
  std::size_t num_threads = 0;  ///< threads for the index search (0 = all cores); results never depend on it
};

/// A candidate surface and its LNBNN score (sum of (sq distance - dist_0), <= 0: lower is better).
struct SurfaceCandidate {
  std::size_t surface = 0;  ///< global surface id in the database
  std::size_t object = 0;   ///< object of that surface
  double score = 0.0;       ///< LNBNN score, <= 0
  std::size_t hits = 0;     ///< query descriptors that scored this surface
};

/// Result of lnbnn(): the top t surfaces, ascending score (ties by surface id).
struct LnbnnResult {
  std::vector<SurfaceCandidate> candidates;  ///< at most t, best first
  std::size_t num_queries = 0;               ///< query descriptors given
  std::size_t num_scored = 0;                ///< queries that had at least 2 neighbours and scored
};

/// LNBNN candidate search (Algorithm 1) of one segment's descriptors against every trained surface.
/// @param db       the merged database (its one index is searched once per query descriptor)
/// @param queries  the segment's descriptors, of the database's dimension
/// @throws c2f::invalid_argument when r == 0, t == 0, the database is empty, the query dimension
///         differs from the database's, or a query value is NaN or infinite
/// When the index returns fewer than r+1 neighbours for a query (a small database, or an
/// approximate index), its last one serves as dist_0 and the ones before it score.
template <class Index, class Features>
[[nodiscard]] LnbnnResult lnbnn(const FeatureDatabase<Index>& db, const Features& queries,
                                const LnbnnParams& params = {}) {
  static_assert(traits::is_features_v<Features>, "c2f::lnbnn: queries need c2f::traits::feature_traits");
  const char* fn = "lnbnn: ";
  detail::require(params.r > 0, fn, "r must be > 0");
  detail::require(params.t > 0, fn, "t must be > 0");
  detail::require(db.size() > 0, fn, "the database is empty");
  const DescriptorMatrix q = copy_descriptors(queries, "lnbnn", db.dim());
  const std::size_t nq = std::size_t(q.rows());
  LnbnnResult result;
  result.num_queries = nq;
  if (nq == 0) return result;

  const std::size_t k = params.r + 1;
  const KnnResults knn = traits::knn_search_batch(db.index(), make_view(q), k, params.num_threads);

  std::vector<double> score(db.num_surfaces(), 0.0);
  std::vector<std::size_t> hits(db.num_surfaces(), 0);
  std::vector<std::size_t> seen_at(db.num_surfaces(), invalid_index);  // query that last scored it
  for (std::size_t i = 0; i < nq; ++i) {
    const std::size_t found = knn.found[i];
    if (found < 2) continue;
    const std::size_t* idx = knn.indices_of(i);
    const float* sq = knn.sq_dists_of(i);
    const double dist0 = sq[found - 1];  // the (r+1)-th neighbour
    ++result.num_scored;
    for (std::size_t j = 0; j + 1 < found; ++j) {  // ascending: the first hit is the nearest occurrence
      const std::size_t s = db.surface_of(idx[j]);
      if (seen_at[s] == i) continue;
      seen_at[s] = i;
      score[s] += double(sq[j]) - dist0;
      ++hits[s];
    }
  }
  std::vector<std::size_t> order;
  for (std::size_t s = 0; s < score.size(); ++s)
    if (hits[s] > 0) order.push_back(s);
  const std::size_t keep = std::min(params.t, order.size());
  std::partial_sort(
      order.begin(), order.begin() + std::ptrdiff_t(keep), order.end(),
      [&](std::size_t a, std::size_t b) { return score[a] < score[b] || (score[a] == score[b] && a < b); });
  order.resize(keep);
  for (std::size_t s : order) result.candidates.push_back({s, db.surface(s).object, score[s], hits[s]});
  return result;
}

}  // namespace c2f
