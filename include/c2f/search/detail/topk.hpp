#pragma once
/// @file
/// Bounded top-k selection with a deterministic order: ascending distance, then ascending index.

#include <algorithm>
#include <cstddef>
#include <limits>
#include <utility>
#include <vector>

namespace c2f::detail {

/// Keeps the `capacity` smallest (sq_dist, index) pairs seen so far.
class TopK {
 public:
  explicit TopK(std::size_t capacity = 0) { reset(capacity); }

  void reset(std::size_t capacity) {
    capacity_ = capacity;
    heap_.clear();
    heap_.reserve(capacity);
  }
  /// Largest kept distance, or +inf while fewer than capacity are kept (a cheap reject test).
  float worst() const {
    return heap_.size() < capacity_ ? std::numeric_limits<float>::infinity() : heap_.front().first;
  }

  void push(float sq_dist, std::size_t index) {
    const Entry e{sq_dist, index};
    if (heap_.size() < capacity_) {
      heap_.push_back(e);
      std::push_heap(heap_.begin(), heap_.end());
    } else if (capacity_ > 0 && e < heap_.front()) {
      std::pop_heap(heap_.begin(), heap_.end());
      heap_.back() = e;
      std::push_heap(heap_.begin(), heap_.end());
    }
  }
  /// The kept pairs, ascending; the heap is consumed.
  std::vector<std::pair<float, std::size_t>>& sorted() {
    std::sort_heap(heap_.begin(), heap_.end());
    return heap_;
  }
  std::size_t size() const { return heap_.size(); }

 private:
  using Entry = std::pair<float, std::size_t>;
  std::size_t capacity_ = 0;
  std::vector<Entry> heap_;
};

}  // namespace c2f::detail
