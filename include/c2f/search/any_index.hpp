#pragma once
/// @file
/// AnyIndex: any type of the index concept behind one type, chosen at run time (a tool that lets its
/// user pick brute force or a graph index, a database whose index type is read from a file). The
/// cost is one virtual call per query or per batch; the held index is shared, not copied, by copies.

#include <cstddef>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// A type-erased index: holds any type I with `traits::is_index_v<I>` and forwards size(), dim(),
/// knn_search() and the batch search (the held type's own batch search when it has one).
class AnyIndex {
 public:
  AnyIndex() = default;
  /// Takes the index (moved in); `name` says what it is in logs.
  template <class Index, class = std::enable_if_t<!std::is_same_v<std::decay_t<Index>, AnyIndex>>>
  explicit AnyIndex(Index index, std::string name = {})
      : impl_(std::make_shared<Model<std::decay_t<Index>>>(std::move(index))), name_(std::move(name)) {
    C2F_STATIC_ASSERT_INDEX(std::decay_t<Index>);
  }

  bool empty() const { return !impl_; }
  const std::string& name() const { return name_; }
  std::size_t size() const { return impl_ ? impl_->size() : 0; }
  std::size_t dim() const { return impl_ ? impl_->dim() : 0; }
  std::size_t knn_search(const float* query, std::size_t k, std::size_t* out_indices, float* out_sq_dists) const {
    detail::require(bool(impl_), "AnyIndex::knn_search: the index is empty");
    return impl_->knn(query, k, out_indices, out_sq_dists);
  }
  void knn_search_batch(DescriptorView queries, std::size_t k, std::size_t* out_indices, float* out_sq_dists,
                        std::size_t* out_found, std::size_t num_threads) const {
    detail::require(bool(impl_), "AnyIndex::knn_search_batch: the index is empty");
    impl_->batch(queries, k, out_indices, out_sq_dists, out_found, num_threads);
  }
  /// The held index when it is of type I, else nullptr.
  template <class I>
  const I* get() const {
    const auto* m = dynamic_cast<const Model<I>*>(impl_.get());
    return m ? &m->index : nullptr;
  }

 private:
  struct Concept {
    virtual ~Concept() = default;
    virtual std::size_t size() const = 0;
    virtual std::size_t dim() const = 0;
    virtual std::size_t knn(const float*, std::size_t, std::size_t*, float*) const = 0;
    virtual void batch(DescriptorView, std::size_t, std::size_t*, float*, std::size_t*, std::size_t) const = 0;
  };
  template <class I>
  struct Model final : Concept {
    explicit Model(I i) : index(std::move(i)) {}
    std::size_t size() const override { return traits::index_size(index); }
    std::size_t dim() const override { return traits::index_dim(index); }
    std::size_t knn(const float* q, std::size_t k, std::size_t* idx, float* sq) const override {
      return traits::knn_search(index, q, k, idx, sq);
    }
    void batch(DescriptorView queries, std::size_t k, std::size_t* idx, float* sq, std::size_t* found,
               std::size_t threads) const override {
      traits::knn_search_batch_into(index, queries, k, idx, sq, found, threads);  // its own, or c2f's loop
    }
    I index;
  };
  std::shared_ptr<const Concept> impl_;
  std::string name_;
};

}  // namespace c2f
