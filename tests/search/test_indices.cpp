// Conformance suite over every exact index type: equal to a naive reference, ascending order,
// batch == single, the same result whatever the thread count, clear errors on bad input.
#include <catch2/catch.hpp>

#include "c2f/search/any_index.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/index_traits.hpp"
#include "c2f/search/kdtree_index.hpp"
#include "test_helpers.hpp"

namespace {

/// An index type defined only in this test, plugged in through an index_traits specialisation
/// (no members of the concept's names): proves a user type works without touching c2f.
struct TestOnlyScan {
  c2f::DescriptorMatrix rows;
};

}  // namespace

template <>
struct c2f::traits::index_traits<TestOnlyScan> {
  static std::size_t size(const TestOnlyScan& s) { return std::size_t(s.rows.rows()); }
  static std::size_t dim(const TestOnlyScan& s) { return std::size_t(s.rows.cols()); }
  static std::size_t knn_search(const TestOnlyScan& s, const float* q, std::size_t k, std::size_t* idx, float* sq) {
    const auto r = c2f::test::naive_knn(s.rows, q, k);
    for (std::size_t i = 0; i < r.size(); ++i) {
      idx[i] = r[i].second;
      sq[i] = float(r[i].first);
    }
    return r.size();
  }
};

namespace {

template <class Index>
Index make_index(const c2f::DescriptorMatrix& data) {
  if constexpr (std::is_same_v<Index, TestOnlyScan>)
    return TestOnlyScan{data};
  else
    return Index(c2f::make_view(data));
}

}  // namespace

TEMPLATE_TEST_CASE("exact indices equal the naive reference", "[search][conformance]", c2f::BruteForceIndex,
                   c2f::KdTreeIndex, TestOnlyScan) {
  const std::size_t d = GENERATE(3, 32, 352);
  const bool clustered = GENERATE(false, true);
  const auto data = clustered ? c2f::test::clustered_rows(1500, d, 20, 0.05f, 7) : c2f::test::random_rows(1500, d, 7);
  const auto queries = clustered ? c2f::test::clustered_rows(40, d, 20, 0.05f, 8) : c2f::test::random_rows(40, d, 8);
  const TestType index = make_index<TestType>(data);
  REQUIRE(c2f::traits::index_size(index) == 1500);
  REQUIRE(c2f::traits::index_dim(index) == d);
  const std::size_t k = 11;
  const auto batch = c2f::traits::knn_search_batch(index, c2f::make_view(queries), k, 2);
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    const auto ref = c2f::test::naive_knn(data, queries.row(q).data(), k);
    std::vector<std::size_t> idx(k);
    std::vector<float> sq(k);
    const std::size_t n = c2f::traits::knn_search(index, queries.row(q).data(), k, idx.data(), sq.data());
    REQUIRE(n == k);
    REQUIRE(batch.found[std::size_t(q)] == k);
    for (std::size_t j = 0; j < k; ++j) {
      CHECK(sq[j] == Approx(ref[j].first).epsilon(1e-5).margin(1e-6));
      CHECK(batch.sq_dists_of(std::size_t(q))[j] == Approx(ref[j].first).epsilon(1e-5).margin(1e-6));
      if (j > 0) CHECK(sq[j] >= sq[j - 1]);
    }
    // The row at each rank is one whose true distance is the reference distance at that rank
    // (float rounding may swap near-ties, never bring in a farther row).
    for (std::size_t j = 0; j < k; ++j) {
      const double d_idx =
          c2f::test::naive_knn(data.middleRows(Eigen::Index(idx[j]), 1), queries.row(q).data(), 1)[0].first;
      const std::size_t bj = batch.indices_of(std::size_t(q))[j];
      const double d_batch =
          c2f::test::naive_knn(data.middleRows(Eigen::Index(bj), 1), queries.row(q).data(), 1)[0].first;
      CHECK(d_idx == Approx(ref[j].first).epsilon(1e-5).margin(1e-6));
      CHECK(d_batch == Approx(ref[j].first).epsilon(1e-5).margin(1e-6));
    }
    CHECK(std::count(idx.begin(), idx.end(), ref[0].second) == 1);  // the nearest row is always found
  }
}

TEMPLATE_TEST_CASE("indices return fewer than k when they hold fewer rows", "[search][conformance]",
                   c2f::BruteForceIndex, c2f::KdTreeIndex) {
  const auto data = c2f::test::random_rows(5, 8, 1);
  const TestType index(c2f::make_view(data));
  std::vector<std::size_t> idx(10);
  std::vector<float> sq(10);
  CHECK(c2f::traits::knn_search(index, data.row(2).data(), 10, idx.data(), sq.data()) == 5);
  CHECK(idx[0] == 2);
  CHECK(sq[0] == Approx(0.f).margin(1e-6));
  const auto batch = c2f::traits::knn_search_batch(index, c2f::make_view(data), 10);
  CHECK(batch.found[0] == 5);
  CHECK(batch.indices_of(0)[5] == c2f::invalid_index);
}

TEMPLATE_TEST_CASE("indices refuse bad input", "[search][errors]", c2f::BruteForceIndex, c2f::KdTreeIndex) {
  auto data = c2f::test::random_rows(50, 16, 1);
  const TestType index(c2f::make_view(data));
  std::vector<std::size_t> idx(4);
  std::vector<float> sq(4);
  CHECK_THROWS_AS(index.knn_search(data.row(0).data(), 0, idx.data(), sq.data()), c2f::invalid_argument);
  const auto wrong_dim = c2f::test::random_rows(3, 15, 2);
  CHECK_THROWS_WITH(c2f::traits::knn_search_batch(index, c2f::make_view(wrong_dim), 3),
                    Catch::Contains("dimension 15") && Catch::Contains("16"));
  data(17, 3) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(TestType(c2f::make_view(data)), Catch::Contains("row 17"));
  data(17, 3) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(TestType(c2f::make_view(data)), c2f::invalid_argument);
}

TEST_CASE("brute force batch search is the same with 1 and 2 threads and any block size", "[search][determinism]") {
  const auto data = c2f::test::clustered_rows(5000, 352, 30, 0.02f, 3);
  const auto queries = c2f::test::clustered_rows(301, 352, 30, 0.02f, 4);
  const c2f::BruteForceIndex index(c2f::make_view(data));
  const auto one = c2f::traits::knn_search_batch(index, c2f::make_view(queries), 11, 1);
  const auto two = c2f::traits::knn_search_batch(index, c2f::make_view(queries), 11, 2);
  CHECK(one.indices == two.indices);
  CHECK(one.sq_dists == two.sq_dists);
  c2f::BruteForceParams small;
  small.query_block = 7;
  small.data_block = 333;
  const c2f::BruteForceIndex other(c2f::make_view(data), small);
  const auto three = c2f::traits::knn_search_batch(other, c2f::make_view(queries), 11, 2);
  CHECK(one.indices == three.indices);
  CHECK(one.sq_dists == three.sq_dists);
}

TEST_CASE("KD tree over 3-D points from an Eigen::Matrix3Xf", "[search]") {
  Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 1000);
  const c2f::KdTreeIndex tree(c2f::make_view(pts));
  const Eigen::Vector3f q = pts.col(123) + Eigen::Vector3f(1e-4f, 0, 0);
  std::size_t idx = 0;
  float sq = 0;
  REQUIRE(tree.knn_search(q.data(), 1, &idx, &sq) == 1);
  CHECK(idx == 123);
  CHECK(sq == Approx(1e-8f).margin(1e-9));
}

TEST_CASE("nearest_within: the KD tree's bounded search finds what the unbounded one finds, within the bound",
          "[search]") {
  Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 3000);
  pts.rightCols(500) = pts.leftCols(500);  // duplicates: ties in distance
  const c2f::KdTreeIndex tree(c2f::make_view(pts));
  const c2f::BruteForceIndex scan(c2f::make_view(pts));
  const Eigen::Matrix3Xf queries = 1.3f * Eigen::Matrix3Xf::Random(3, 2000);  // some outside the cloud
  std::size_t found = 0, missed = 0;
  for (const float bound : {1e-4f, 4e-3f, 0.05f}) {
    for (Eigen::Index q = 0; q < queries.cols(); ++q) {
      std::size_t i_all = 0, i_kd = 7, i_scan = 7;
      float d_all = 0, d_kd = -1, d_scan = -1;
      REQUIRE(tree.knn_search(queries.col(q).data(), 1, &i_all, &d_all) == 1);
      const std::size_t n_kd = c2f::traits::nearest_within(tree, queries.col(q).data(), bound, &i_kd, &d_kd);
      const std::size_t n_scan = c2f::traits::nearest_within(scan, queries.col(q).data(), bound, &i_scan, &d_scan);
      CHECK(n_scan == n_kd);  // the generic path (nearest row, kept when within) agrees
      if (d_all < bound) {
        REQUIRE(n_kd == 1);
        CHECK(i_kd == i_all);
        CHECK(d_kd == d_all);
        CHECK(d_scan == Approx(d_kd).margin(1e-6));
        ++found;
      } else {
        CHECK(n_kd == 0);
        CHECK(i_kd == 7);  // nothing written
        ++missed;
      }
    }
  }
  CHECK(found > 500);
  CHECK(missed > 500);
  std::size_t idx = 0;
  float sq = 0;
  CHECK(tree.nearest_within(pts.col(0).data(), 0.0f, &idx, &sq) == 0);  // an empty bound finds nothing
}

TEST_CASE("an empty index finds nothing", "[search]") {
  const c2f::DescriptorMatrix empty(0, 8);
  const c2f::BruteForceIndex bf(c2f::make_view(empty));
  const c2f::KdTreeIndex kd(c2f::make_view(empty));
  float q[8] = {};
  std::size_t idx[3] = {};
  float sq[3] = {};
  CHECK(bf.knn_search(q, 3, idx, sq) == 0);
  CHECK(kd.knn_search(q, 3, idx, sq) == 0);
}

TEST_CASE("AnyIndex forwards to the index it holds: single, batch, and the held type", "[search][any]") {
  const c2f::DescriptorMatrix data = c2f::test::random_rows(300, 24, 11);
  const c2f::DescriptorMatrix queries = c2f::test::random_rows(20, 24, 12);
  const c2f::BruteForceIndex exact(c2f::make_view(data));
  const c2f::AnyIndex any(c2f::BruteForceIndex(c2f::make_view(data)), "brute_force");
  const c2f::AnyIndex user(TestOnlyScan{data});  // a type with traits only, no batch search of its own
  STATIC_REQUIRE(c2f::traits::is_index_v<c2f::AnyIndex>);
  CHECK(any.size() == 300);
  CHECK(any.dim() == 24);
  CHECK(any.name() == "brute_force");
  REQUIRE(any.get<c2f::BruteForceIndex>() != nullptr);
  CHECK(any.get<TestOnlyScan>() == nullptr);
  const c2f::KnnResults a = c2f::traits::knn_search_batch(any, c2f::make_view(queries), 5);
  const c2f::KnnResults b = c2f::traits::knn_search_batch(exact, c2f::make_view(queries), 5);
  const c2f::KnnResults u = c2f::traits::knn_search_batch(user, c2f::make_view(queries), 5);
  CHECK(a.indices == b.indices);
  CHECK(a.sq_dists == b.sq_dists);
  CHECK(u.indices == b.indices);
  std::size_t idx[5];
  float sq[5];
  REQUIRE(c2f::traits::knn_search(any, queries.row(3).data(), 5, idx, sq) == 5);
  for (int i = 0; i < 5; ++i) CHECK(idx[i] == b.indices_of(3)[i]);
  const c2f::AnyIndex copy = any;  // copies share the index
  CHECK(copy.get<c2f::BruteForceIndex>() == any.get<c2f::BruteForceIndex>());
  const c2f::AnyIndex none;
  CHECK(none.empty());
  CHECK(none.size() == 0);
  CHECK_THROWS_AS(none.knn_search(queries.row(0).data(), 1, idx, sq), c2f::invalid_argument);
}
