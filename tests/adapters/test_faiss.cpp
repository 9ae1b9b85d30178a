#include <catch2/catch.hpp>

#include "c2f/faiss/faiss_index.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "test_helpers.hpp"

TEST_CASE("FAISS Flat is exact and IVF reaches high recall", "[adapters][faiss]") {
  const auto data = c2f::test::clustered_rows(8000, 128, 40, 0.05f, 51);
  const auto queries = c2f::test::clustered_rows(200, 128, 40, 0.05f, 52);
  const c2f::BruteForceIndex exact(c2f::make_view(data));
  const auto ref = c2f::traits::knn_search_batch(exact, c2f::make_view(queries), 5);
  c2f::FaissParams flat;
  flat.factory = "Flat";
  const c2f::FaissIndex f(c2f::make_view(data), flat);
  const auto a = c2f::traits::knn_search_batch(f, c2f::make_view(queries), 5);
  CHECK(a.indices == ref.indices);
  c2f::FaissParams ivf;
  ivf.factory = "IVF64,Flat";
  ivf.nprobe = 8;
  const c2f::FaissIndex g(c2f::make_view(data), ivf);
  const auto b = c2f::traits::knn_search_batch(g, c2f::make_view(queries), 5);
  std::size_t hit = 0;
  for (std::size_t q = 0; q < 200; ++q) hit += b.indices_of(q)[0] == ref.indices_of(q)[0];
  CHECK(double(hit) / 200 >= 0.95);
  std::size_t one = 0;
  float sq = 0;
  REQUIRE(g.knn_search(queries.data(), 1, &one, &sq) == 1);
  CHECK(one == b.indices_of(0)[0]);
  c2f::FaissParams bad;
  bad.factory = "NoSuchIndex";
  CHECK_THROWS_WITH(c2f::FaissIndex(c2f::make_view(data), bad), Catch::Contains("NoSuchIndex"));
}
