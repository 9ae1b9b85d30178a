#pragma once
/// @file
/// Naive Bayes Nearest Neighbour (Boiman, Shechtman & Irani, CVPR 2008), Eq. 5 of the paper:
/// C = argmin_C sum_i ||d_i - NN_C(d_i)||^2, with one index per object. The baseline that LNBNN
/// replaces: its cost grows linearly with the number of objects.

#include <algorithm>
#include <cstddef>
#include <numeric>
#include <vector>

#include "c2f/core/descriptors.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/traits.hpp"
#include "c2f/search/feature_database.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// Parameters of Nbnn::classify().
struct NbnnParams {
  std::size_t num_threads = 0;  ///< threads for the index searches (0 = all cores)
};

/// One object's NBNN distance: the sum over query descriptors of the squared distance to the
/// object's nearest descriptor (lower is better).
struct ObjectScore {
  std::size_t object = 0;
  double sum_sq_dist = 0.0;
};

/// Per-object indices over a FeatureDatabase's row ranges (views: the database must outlive it).
template <class Index>
class Nbnn {
 public:
  C2F_STATIC_ASSERT_INDEX(Index);

  /// Builds one index per object with `make_index(DescriptorView object_rows)`.
  template <class DbIndex, class MakeIndex>
  Nbnn(const FeatureDatabase<DbIndex>& db, MakeIndex&& make_index) {
    detail::require(db.size() > 0, "Nbnn: the database is empty");
    dim_ = db.dim();
    for (std::size_t o = 0; o < db.num_objects(); ++o) {
      const auto [first, count] = db.object_rows(o);
      indices_.push_back(make_index(DescriptorView(db.descriptor(first), Eigen::Index(count), Eigen::Index(dim_))));
    }
  }

  std::size_t num_objects() const { return indices_.size(); }

  /// Eq. 5 for every object, sorted ascending (ties by object id).
  /// @throws c2f::invalid_argument on a dimension mismatch or a NaN/inf query value
  template <class Features>
  [[nodiscard]] std::vector<ObjectScore> classify(const Features& queries, const NbnnParams& params = {}) const {
    static_assert(traits::is_features_v<Features>, "c2f::Nbnn: queries need c2f::traits::feature_traits");
    const DescriptorMatrix q = copy_descriptors(queries, "Nbnn::classify", dim_);
    const std::size_t nq = std::size_t(q.rows());
    std::vector<ObjectScore> scores(indices_.size());
    for (std::size_t o = 0; o < indices_.size(); ++o) {
      scores[o].object = o;
      if (nq == 0) continue;
      const KnnResults knn = traits::knn_search_batch(indices_[o], make_view(q), 1, params.num_threads);
      for (std::size_t i = 0; i < nq; ++i)
        if (knn.found[i] > 0) scores[o].sum_sq_dist += knn.sq_dists[i];
    }
    std::sort(scores.begin(), scores.end(), [](const ObjectScore& a, const ObjectScore& b) {
      return a.sum_sq_dist < b.sum_sq_dist || (a.sum_sq_dist == b.sum_sq_dist && a.object < b.object);
    });
    return scores;
  }

 private:
  std::vector<Index> indices_;
  std::size_t dim_ = 0;
};

template <class DbIndex, class MakeIndex>
Nbnn(const FeatureDatabase<DbIndex>&, MakeIndex&&)
    -> Nbnn<std::decay_t<decltype(std::declval<MakeIndex>()(std::declval<DescriptorView>()))>>;

}  // namespace c2f
