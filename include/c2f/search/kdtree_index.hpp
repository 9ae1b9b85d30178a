#pragma once
/// @file
/// Exact KD-tree index (nanoflann). Right for 3-D points (ICP, neighbourhoods); poor for 128-352-D
/// descriptors, where every query visits most leaves: use BruteForceIndex or a graph index there.

#include <memory>
#include <nanoflann.hpp>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// Parameters of KdTreeIndex.
struct KdTreeParams {
  std::size_t leaf_max_size = 10;  ///< rows per leaf
};

/// Exact k-NN through a nanoflann KD tree over a view of N x D rows (the data must outlive it). Rows of three
/// values (points) get a tree of that dimension fixed at compile time (unrolled distances, no allocation per
/// query); any other width a tree of run-time dimension. Both give the same rows and distances.
class KdTreeIndex {
 public:
  using Params = KdTreeParams;

  KdTreeIndex() = default;

  /// @throws c2f::invalid_argument when a value is NaN or infinite, or D == 0 with N > 0
  explicit KdTreeIndex(DescriptorView data, const Params& params = {}) : impl_(std::make_unique<Impl>(data)) {
    detail::require(data.rows() == 0 || data.cols() > 0, "KdTreeIndex: data has zero columns");
    for (Eigen::Index i = 0; i < data.rows(); ++i)
      detail::require(detail::all_finite(data.row(i).data(), std::size_t(data.cols())), "KdTreeIndex: data row ", i,
                      " has a NaN or infinite value");
    if (data.rows() == 0) return;
    const nanoflann::KDTreeSingleIndexAdaptorParams tree_params(params.leaf_max_size);
    if (data.cols() == 3)
      impl_->tree3 = std::make_unique<Tree3>(3, impl_->adaptor3, tree_params);
    else
      impl_->tree = std::make_unique<Tree>(int(data.cols()), impl_->adaptor, tree_params);
  }

  std::size_t size() const { return impl_ ? impl_->adaptor.rows : 0; }
  std::size_t dim() const { return impl_ ? impl_->adaptor.cols : 0; }

  /// Exact k nearest rows, ascending squared L2. Thread-safe.
  std::size_t knn_search(const float* query, std::size_t k, std::size_t* out_indices, float* out_sq_dists) const {
    detail::require(k > 0, "KdTreeIndex::knn_search: k must be > 0");
    if (!built()) return 0;
    return with_tree<std::size_t>(
        [&](const auto& tree) { return tree.knnSearch(query, k, out_indices, out_sq_dists); });
  }

  /// The nearest row if its squared distance is below max_sq: the search starts with that bound, so
  /// branches farther away are never visited (a query with nothing near costs one descent and little
  /// backtracking). The row is the one knn_search(query, 1, ...) finds whenever that one is within the
  /// bound (up to float rounding right at the bound). Thread-safe.
  /// @return 1 when found (written to out_index / out_sq_dist), 0 otherwise
  std::size_t nearest_within(const float* query, float max_sq, std::size_t* out_index, float* out_sq_dist) const {
    if (!built() || !(max_sq > 0.0f)) return 0;
    NearestWithin result{max_sq};
    with_tree<bool>([&](const auto& tree) { return tree.findNeighbors(result, query, SearchOptions()); });
    if (!result.found) return 0;
    *out_index = result.index;
    *out_sq_dist = result.sq_dist;
    return 1;
  }

 private:
  bool built() const { return impl_ && (impl_->tree || impl_->tree3); }
  /// f(tree) on the tree that was built (of rows of three values, or of any other width)
  template <class R, class F>
  R with_tree(F&& f) const {
    return impl_->tree3 ? f(*impl_->tree3) : f(*impl_->tree);
  }

  /// The result set of nearest_within: the one closest row below a bound. It is the interface nanoflann's
  /// search asks of a result set (the same in its 1.4 and 1.5 series), so no result set of nanoflann's is
  /// assumed to expose its bound for writing.
  struct NearestWithin {
    using DistanceType = float;
    using IndexType = std::size_t;
    float sq_dist;  ///< the bound, then the best distance found: the search prunes branches with it
    std::size_t index = 0;
    bool found = false;
    std::size_t size() const { return found ? 1 : 0; }
    bool full() const { return true; }  // the bound counts as a result: pruning starts at once
    float worstDist() const { return sq_dist; }
    bool addPoint(float dist, std::size_t i) {
      if (dist < sq_dist) {
        sq_dist = dist;
        index = i;
        found = true;
      }
      return true;  // search on
    }
  };
#if defined(NANOFLANN_VERSION) && NANOFLANN_VERSION >= 0x150
  using SearchOptions = nanoflann::SearchParameters;  // renamed in nanoflann 1.5
#else
  using SearchOptions = nanoflann::SearchParams;
#endif

  template <int Dim>  // Dim > 0: the row width, known at compile time; -1: `cols`
  struct Adaptor {
    const float* data;
    std::size_t rows, cols;
    std::size_t kdtree_get_point_count() const { return rows; }
    float kdtree_get_pt(std::size_t i, std::size_t d) const {
      return data[i * (Dim > 0 ? std::size_t(Dim) : cols) + d];
    }
    template <class BBox>
    bool kdtree_get_bbox(BBox&) const {
      return false;
    }
  };
  template <int Dim>
  using TreeOf =
      nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Adaptor<Dim>, float, std::size_t>,
                                          Adaptor<Dim>, Dim, std::size_t>;
  using Tree = TreeOf<-1>;
  using Tree3 = TreeOf<3>;
  struct Impl {  // heap-held so that the tree's reference to the adaptor survives moves
    explicit Impl(DescriptorView d)
        : adaptor{d.data(), std::size_t(d.rows()), std::size_t(d.cols())},
          adaptor3{d.data(), std::size_t(d.rows()), std::size_t(d.cols())} {}
    Adaptor<-1> adaptor;
    Adaptor<3> adaptor3;
    std::unique_ptr<Tree> tree;    // rows of any other width
    std::unique_ptr<Tree3> tree3;  // rows of three values
  };
  std::unique_ptr<Impl> impl_;
};

}  // namespace c2f
