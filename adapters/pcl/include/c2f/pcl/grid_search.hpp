#pragma once
/// @file
/// A fixed-radius neighbour search for PCL's feature estimators: a voxel grid whose cells are one radius
/// wide (a sphere of that radius touches at most 3 x 3 x 3 of them), with the neighbourhoods of a set of
/// query points searched once, in parallel, and handed out again on every later request.
///
/// Why: pcl::SHOTLocalReferenceFrameEstimationOMP searches each keypoint's neighbourhood twice (once in
/// computeFeature, once more in getLocalRF) and pcl::SHOTEstimationOMP a third time, each with a KD tree
/// (pcl::search::KdTree over FLANN), and on a VGA scene those searches take much of the SHOT stage
/// (docs/concepts.md). The results are PCL's: every point with squared distance below the float square of the
/// radius, sorted by (squared distance, index) as FLANN sorts them.

#include <pcl/common/point_tests.h>
#include <pcl/point_cloud.h>
#include <pcl/search/search.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"

namespace c2f::pcl_adapter {

/// Radius search on a voxel grid, a pcl::search::Search (pass it to an estimator's setSearchMethod()).
/// Queries with another radius than the grid's are answered too (by visiting more cells); k-nearest
/// queries by a linear scan (they are not what the grid is for).
template <class PointT>
class GridRadiusSearch : public ::pcl::search::Search<PointT> {
  using Base = ::pcl::search::Search<PointT>;

 public:
  using PointCloud = typename Base::PointCloud;
  using PointCloudConstPtr = typename Base::PointCloudConstPtr;
  using IndicesConstPtr = typename Base::IndicesConstPtr;
  using Base::nearestKSearch;
  using Base::radiusSearch;

  /// @param cell the grid's cell edge [m]: the radius the estimators will ask for
  /// @throws c2f::invalid_argument when cell is not positive
  explicit GridRadiusSearch(float cell) : Base("GridRadiusSearch", true), cell_(cell) {
    ::c2f::detail::require(cell > 0.0f && std::isfinite(cell), "GridRadiusSearch: the cell edge must be > 0 [m], got ",
                           cell);
  }

  /// Sets the searched points; a second call with the same cloud and indices keeps the grid (and the cache):
  /// PCL's estimators call it on every compute(). Unlike pcl::search::KdTree, points changed in place since
  /// are not seen: make a new GridRadiusSearch for a new cloud.
  void setInputCloud(const PointCloudConstPtr& cloud, const IndicesConstPtr& indices = IndicesConstPtr()) override {
    ::c2f::detail::require(cloud != nullptr, "GridRadiusSearch::setInputCloud: no cloud");
    if (cloud == this->input_ && indices == this->indices_ && !cloud_pts_.empty()) return;
    this->input_ = cloud;
    this->indices_ = indices;
    cached_queries_ = nullptr;
    cached_.clear();
    build();
  }

  /// Searches the neighbourhood of every point of `queries` now (in parallel, `threads` 0 = all cores);
  /// later radiusSearch(queries, i, radius, ...) calls with this radius copy the stored result. The cloud
  /// must outlive the cache (it is recognised by its address).
  void cache(const PointCloud& queries, double radius, std::size_t threads = 0) {
    ::c2f::detail::require(this->input_ != nullptr, "GridRadiusSearch::cache: call setInputCloud first");
    cached_.assign(queries.size(), {});
    ::c2f::detail::parallel_for(queries.size(), threads, [&](std::size_t q) {
      if (::pcl::isXYZFinite(queries[q])) search(queries[q], radius, cached_[q]);
    });
    cached_queries_ = &queries;
    cached_radius_ = radius;
  }

  int radiusSearch(const PointT& point, double radius, ::pcl::Indices& k_indices, std::vector<float>& k_sqr_distances,
                   unsigned int max_nn = 0) const override {
    std::vector<std::uint64_t> found;
    search(point, radius, found);
    return emit(found.data(), found.size(), k_indices, k_sqr_distances, max_nn);
  }

  int radiusSearch(const PointCloud& cloud, ::pcl::index_t index, double radius, ::pcl::Indices& k_indices,
                   std::vector<float>& k_sqr_distances, unsigned int max_nn = 0) const override {
    if (&cloud == cached_queries_ && cloud.size() == cached_.size() && radius == cached_radius_ &&
        std::size_t(index) < cached_.size()) {
      const std::vector<std::uint64_t>& found = cached_[std::size_t(index)];
      return emit(found.data(), found.size(), k_indices, k_sqr_distances, max_nn);
    }
    return radiusSearch(cloud[std::size_t(index)], radius, k_indices, k_sqr_distances, max_nn);
  }

  int nearestKSearch(const PointT& point, int k, ::pcl::Indices& k_indices,
                     std::vector<float>& k_sqr_distances) const override {
    std::vector<std::uint64_t> all(cloud_pts_.size());
    for (std::size_t j = 0; j < cloud_pts_.size(); ++j) all[j] = key(sq_dist(point, cloud_pts_[j]), cloud_idx_[j]);
    const std::size_t n = std::min(all.size(), std::size_t(std::max(k, 0)));
    std::partial_sort(all.begin(), all.begin() + std::ptrdiff_t(n), all.end());
    return emit(all.data(), n, k_indices, k_sqr_distances, 0);
  }

  /// Points in the grid (the finite ones of the input, or of its indices).
  std::size_t size() const { return cloud_pts_.size(); }

 private:
  // a neighbour as one sortable number: the squared distance's bits (non-negative floats order as their
  // bits do) above the point's index, so that sorting gives FLANN's order (distance, then index)
  static std::uint64_t key(float sq, std::uint32_t idx) {
    std::uint32_t bits;
    std::memcpy(&bits, &sq, sizeof bits);
    return (std::uint64_t(bits) << 32) | idx;
  }
  static float key_dist(std::uint64_t k) {
    const std::uint32_t bits = std::uint32_t(k >> 32);
    float sq;
    std::memcpy(&sq, &bits, sizeof sq);
    return sq;
  }
  static float sq_dist(const PointT& a, const Eigen::Vector3f& b) {
    // FLANN's L2_Simple: the squared differences summed in x, y, z order
    float r = 0.0f, d = a.x - b.x();
    r += d * d;
    d = a.y - b.y();
    r += d * d;
    d = a.z - b.z();
    r += d * d;
    return r;
  }

  static int emit(const std::uint64_t* found, std::size_t n, ::pcl::Indices& k_indices,
                  std::vector<float>& k_sqr_distances, unsigned int max_nn) {
    if (max_nn > 0 && n > max_nn) n = max_nn;
    k_indices.resize(n);
    k_sqr_distances.resize(n);
    for (std::size_t j = 0; j < n; ++j) {
      k_indices[j] = ::pcl::index_t(found[j] & 0xffffffffu);
      k_sqr_distances[j] = key_dist(found[j]);
    }
    return int(n);
  }

  void build() {
    cloud_pts_.clear();
    cloud_idx_.clear();
    cell_start_.clear();
    const PointCloud& c = *this->input_;
    ::c2f::detail::require(c.size() < std::size_t(std::numeric_limits<::pcl::index_t>::max()),
                           "GridRadiusSearch: more points than pcl::index_t counts");
    std::vector<std::uint32_t> finite;  // the searched points: the finite ones of the cloud or its indices
    auto take = [&](std::size_t i) {
      if (::pcl::isXYZFinite(c[i])) finite.push_back(std::uint32_t(i));
    };
    if (this->indices_) {
      for (const auto i : *this->indices_) take(std::size_t(i));
    } else {
      for (std::size_t i = 0; i < c.size(); ++i) take(i);
    }
    if (finite.empty()) return;
    lo_ = hi_ = c[finite.front()].getVector3fMap();
    for (std::uint32_t i : finite) {
      lo_ = lo_.cwiseMin(c[i].getVector3fMap());
      hi_ = hi_.cwiseMax(c[i].getVector3fMap());
    }
    // cells of one radius; coarser where that grid would be too large (the answers stay exact)
    edge_ = cell_;
    for (;;) {
      const Eigen::Array3f d = ((hi_ - lo_).array() / edge_).floor() + 1.0f;
      if (double(d.x()) * d.y() * d.z() <= double(1 << 24)) {
        dims_ = d.cast<int>();
        break;
      }
      edge_ *= 2.0f;
    }
    const std::size_t cells = std::size_t(dims_.prod());
    std::vector<std::uint32_t> cell_of(finite.size());
    cell_start_.assign(cells + 1, 0);
    for (std::size_t j = 0; j < finite.size(); ++j) {
      cell_of[j] = std::uint32_t(cell_index(cell_coords(c[finite[j]].getVector3fMap())));
      ++cell_start_[cell_of[j] + 1];
    }
    for (std::size_t k = 0; k < cells; ++k) cell_start_[k + 1] += cell_start_[k];
    std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
    cloud_pts_.resize(finite.size());
    cloud_idx_.resize(finite.size());
    for (std::size_t j = 0; j < finite.size(); ++j) {  // points in cell order, in index order within a cell
      const std::uint32_t at = fill[cell_of[j]]++;
      cloud_pts_[at] = c[finite[j]].getVector3fMap();
      cloud_idx_[at] = finite[j];
    }
  }

  Eigen::Array3i cell_coords(const Eigen::Vector3f& p) const {  // clamped in float: no overflowing cast
    return ((p - lo_).array() / edge_).floor().max(0.0f).min((dims_ - 1).cast<float>()).cast<int>();
  }
  std::size_t cell_index(const Eigen::Array3i& g) const {
    return (std::size_t(g.z()) * std::size_t(dims_.y()) + std::size_t(g.y())) * std::size_t(dims_.x()) +
           std::size_t(g.x());
  }

  void search(const PointT& p, double radius, std::vector<std::uint64_t>& found) const {
    found.clear();
    if (cloud_pts_.empty() || !(radius > 0.0)) return;
    const float r2 = static_cast<float>(radius * radius);  // PCL's KdTreeFLANN: FLANN gets the float square
    const Eigen::Vector3f q(p.x, p.y, p.z);
    const float r = float(radius) * 1.0001f;  // a hair more: cells are a superset, the distance test decides
    const Eigen::Vector3f a = q.array() - r, b = q.array() + r;
    if ((b.array() < lo_.array()).any() || (a.array() > hi_.array()).any()) return;
    const Eigen::Array3i g0 = cell_coords(a), g1 = cell_coords(b);
    for (int z = g0.z(); z <= g1.z(); ++z)
      for (int y = g0.y(); y <= g1.y(); ++y) {
        const std::size_t row = cell_index(Eigen::Array3i(0, y, z));
        const std::uint32_t s = cell_start_[row + std::size_t(g0.x())], e = cell_start_[row + std::size_t(g1.x()) + 1];
        for (std::uint32_t j = s; j < e; ++j) {  // the row's cells g0.x..g1.x are contiguous
          const float d = sq_dist(p, cloud_pts_[j]);
          if (d < r2) found.push_back(key(d, cloud_idx_[j]));
        }
      }
    sort_keys(found);
  }

  // Sorts neighbour keys ascending: a least-significant-byte radix sort (a byte every key shares is skipped),
  // std::sort for short lists. The keys are distinct (the index is part of each), so the order is the one any
  // sort gives; a neighbourhood of SHOT's support has thousands of points, where the radix sort is the faster.
  static void sort_keys(std::vector<std::uint64_t>& keys) {
    const std::size_t n = keys.size();
    if (n < 256) {
      std::sort(keys.begin(), keys.end());
      return;
    }
    std::array<std::array<std::uint32_t, 256>, 8> count{};
    for (const std::uint64_t k : keys)
      for (std::size_t b = 0; b < 8; ++b) ++count[b][(k >> (8 * b)) & 0xffu];
    thread_local std::vector<std::uint64_t> spare;
    spare.resize(n);
    std::uint64_t* from = keys.data();
    std::uint64_t* to = spare.data();
    for (std::size_t b = 0; b < 8; ++b) {
      std::array<std::uint32_t, 256>& c = count[b];
      if (c[(from[0] >> (8 * b)) & 0xffu] == n) continue;  // every key has this byte
      std::uint32_t sum = 0;
      for (std::uint32_t& x : c) {
        const std::uint32_t here = x;
        x = sum;
        sum += here;
      }
      for (std::size_t i = 0; i < n; ++i) to[c[(from[i] >> (8 * b)) & 0xffu]++] = from[i];
      std::swap(from, to);
    }
    if (from != keys.data()) std::copy(from, from + n, keys.data());
  }

  float cell_;
  float edge_ = 0.0f;
  Eigen::Vector3f lo_ = Eigen::Vector3f::Zero(), hi_ = Eigen::Vector3f::Zero();
  Eigen::Array3i dims_ = Eigen::Array3i::Ones();
  std::vector<std::uint32_t> cell_start_;  // first point of each cell (cells in x-fastest order), plus the end
  std::vector<Eigen::Vector3f> cloud_pts_;
  std::vector<std::uint32_t> cloud_idx_;
  const PointCloud* cached_queries_ = nullptr;
  double cached_radius_ = 0.0;
  std::vector<std::vector<std::uint64_t>> cached_;  // each query's neighbours, sorted keys
};

}  // namespace c2f::pcl_adapter
