#include <catch2/catch.hpp>

#include "../examples/common/synthetic_features.hpp"
#include "c2f/hnswlib/hnsw_index.hpp"
#include "c2f/recognition/voting.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/lnbnn.hpp"
#include "test_helpers.hpp"

TEST_CASE("HNSW reaches high recall against the exact index", "[adapters][hnswlib]") {
  // SHOT-like descriptors: 20 objects x 37 views, 352-D (isotropic Gaussian clusters would be a
  // worst case no real descriptor set resembles).
  // (under ASan, where hnswlib runs without SIMD, 8 objects: the same code on a smaller graph)
  const std::size_t objects = c2f::test::kSanitized ? 8 : 20;
  c2f::examples::SyntheticFeatureParams sp;
  sp.num_objects = objects;
  const c2f::examples::SyntheticFeatureWorld world(sp);
  c2f::FeatureDatabaseBuilder b1, b2;
  c2f::examples::add_to_builder(world, b1);
  c2f::examples::add_to_builder(world, b2);
  const auto exact_db = b1.build<c2f::BruteForceIndex>();
  const auto graph_db = b2.build<c2f::HnswIndex>();
  const auto& graph = graph_db.index();
  REQUIRE(graph.size() == exact_db.size());
  REQUIRE(graph.dim() == 352);
  std::size_t hit1 = 0, hit10 = 0, total = 0, lnbnn_same = 0;
  for (std::size_t o = 0; o < objects; ++o, total += 100) {
    const auto queries = world.query(o, 0.4 + 0.3 * double(o), 100, 0.25f, 0.2f, 500 + o);
    const auto a = c2f::traits::knn_search_batch(exact_db.index(), c2f::make_view(queries), 10);
    const auto b = c2f::traits::knn_search_batch(graph, c2f::make_view(queries), 10, 2);
    for (std::size_t q = 0; q < 100; ++q) {
      hit1 += a.indices_of(q)[0] == b.indices_of(q)[0];
      for (std::size_t j = 0; j < 10; ++j)
        hit10 += std::count(b.indices_of(q), b.indices_of(q) + 10, a.indices_of(q)[j]) > 0;
      for (std::size_t j = 1; j < b.found[q]; ++j) CHECK(b.sq_dists_of(q)[j] >= b.sq_dists_of(q)[j - 1]);
    }
    lnbnn_same += c2f::vote(c2f::lnbnn(graph_db, queries)).front().object == o;
  }
  CHECK(double(hit1) / double(total) >= 0.95);
  CHECK(double(hit10) / double(total * 10) >= 0.9);
  CHECK(lnbnn_same == objects);  // the coarse stage finds every object through the graph index
}

TEST_CASE("HNSW with one build thread is deterministic and refuses bad input", "[adapters][hnswlib]") {
  auto data = c2f::test::clustered_rows(2000, 64, 20, 0.05f, 41);
  const auto queries = c2f::test::clustered_rows(50, 64, 20, 0.05f, 42);
  const c2f::HnswIndex g1(c2f::make_view(data)), g2(c2f::make_view(data));
  const auto a = c2f::traits::knn_search_batch(g1, c2f::make_view(queries), 5, 1);
  const auto b = c2f::traits::knn_search_batch(g2, c2f::make_view(queries), 5, 2);
  CHECK(a.indices == b.indices);
  CHECK(a.sq_dists == b.sq_dists);
  std::size_t idx[5];
  float sq[5];
  CHECK_THROWS_AS(g1.knn_search(queries.data(), 0, idx, sq), c2f::invalid_argument);
  data(5, 5) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(c2f::HnswIndex(c2f::make_view(data)), Catch::Contains("row 5"));
}
