#pragma once
/// @file
/// A minimal deterministic parallel loop: tasks are independent, so results never depend on
/// which thread ran which task or on the thread count.

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#include "c2f/core/types.hpp"

namespace c2f::detail {

/// Runs fn(task) for task in [0, num_tasks) on up to `num_threads` threads (0 = all cores).
/// The first exception thrown by a task is rethrown on the calling thread.
template <class Fn>
void parallel_for(std::size_t num_tasks, std::size_t num_threads, Fn&& fn) {
  const std::size_t threads = std::min(resolve_threads(num_threads), num_tasks);
  if (threads <= 1) {
    for (std::size_t t = 0; t < num_tasks; ++t) fn(t);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto worker = [&] {
    for (;;) {
      const std::size_t t = next.fetch_add(1);
      if (t >= num_tasks) return;
      try {
        fn(t);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        next.store(num_tasks);
      }
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (std::size_t i = 0; i + 1 < threads; ++i) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace c2f::detail
