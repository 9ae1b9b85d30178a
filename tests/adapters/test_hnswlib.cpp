#include <cstring>

#include <catch2/catch.hpp>

#include "../examples/common/synthetic_features.hpp"
#include "c2f/hnswlib/hnsw_index.hpp"
#include "c2f/recognition/voting.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/graph_index.hpp"
#include "c2f/search/lnbnn.hpp"
#include "test_helpers.hpp"

TEST_CASE("HNSW reaches high recall against the exact index", "[adapters][hnswlib]") {
  // SHOT-like descriptors: 20 objects x 37 views, 352-D (isotropic Gaussian clusters would be a
  // worst case no real descriptor set resembles).
  // (under ASan, where hnswlib runs without SIMD, 8 objects and ef_construction 100: the same code on
  // a smaller graph)
  const std::size_t objects = c2f::test::kSanitized ? 8 : 20;
  c2f::examples::SyntheticFeatureParams sp;
  sp.num_objects = objects;
  const c2f::examples::SyntheticFeatureWorld world(sp);
  c2f::FeatureDatabaseBuilder b1, b2;
  c2f::examples::add_to_builder(world, b1);
  c2f::examples::add_to_builder(world, b2);
  const auto exact_db = b1.build<c2f::BruteForceIndex>();
  c2f::HnswParams hp;
  if (c2f::test::kSanitized) hp.ef_construction = 100;  // the same code, half the build work under ASan
  const auto graph_db = b2.build<c2f::HnswIndex>(hp);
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

namespace {
/// n queries: noisy copies (sigma 0.01) of every `stride`-th row of `data`, so that their nearest rows are well
/// defined.
c2f::DescriptorMatrix noisy_copies(const c2f::DescriptorMatrix& data, Eigen::Index n, Eigen::Index stride,
                                   std::uint32_t seed) {
  c2f::DescriptorMatrix queries(n, data.cols());
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.f, 0.01f);
  for (Eigen::Index q = 0; q < n; ++q)
    for (Eigen::Index j = 0; j < data.cols(); ++j) queries(q, j) = data(q * stride, j) + noise(rng);
  return queries;
}

/// The n rows a search returned for `query` carry their exact squared L2 (not a code distance), ascending.
void check_exact_ascending(const c2f::DescriptorMatrix& data, const float* query, const std::size_t* idx,
                           const float* sq, std::size_t n) {
  const Eigen::Map<const Eigen::RowVectorXf> q(query, data.cols());
  for (std::size_t j = 0; j < n; ++j) {
    const double exact = (data.row(Eigen::Index(idx[j])) - q).squaredNorm();
    CHECK(std::abs(double(sq[j]) - exact) <= 1e-5 * std::max(1.0, exact));
    if (j > 0) CHECK(sq[j] >= sq[j - 1]);
  }
}
}  // namespace

TEST_CASE("HNSW over 8-bit codes: exact distances, batch equals single queries, both modes reach recall",
          "[adapters][hnswlib]") {
  const auto data = c2f::test::clustered_rows(3000, 64, 30, 0.05f, 51);
  const auto queries = noisy_copies(data, 200, 13, 52);
  const std::size_t k = 8;
  c2f::HnswParams fp;
  fp.quantize = false;
  c2f::HnswParams sp;
  sp.stop_ratio = 1.5f;
  const c2f::HnswIndex coded(c2f::make_view(data)), floats(c2f::make_view(data), fp), stopped(c2f::make_view(data), sp);
  const auto batch = c2f::traits::knn_search_batch(coded, c2f::make_view(queries), k, 2);
  std::size_t hits[3] = {0, 0, 0};
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    const auto truth = c2f::test::naive_knn(data, queries.row(q).data(), k);
    std::size_t idx[k];
    float sq[k];
    const std::size_t n = coded.knn_search(queries.row(q).data(), k, idx, sq);
    REQUIRE(n == k);
    check_exact_ascending(data, queries.row(q).data(), idx, sq, n);
    for (std::size_t j = 0; j < n; ++j) {
      // the same answer from the batch search, which ran the queries in another order on 2 threads
      CHECK(batch.indices_of(std::size_t(q))[j] == idx[j]);
      CHECK(batch.sq_dists_of(std::size_t(q))[j] == sq[j]);
    }
    CHECK(batch.found[std::size_t(q)] == n);
    hits[0] += idx[0] == truth[0].second;
    REQUIRE(floats.knn_search(queries.row(q).data(), k, idx, sq) == k);
    hits[1] += idx[0] == truth[0].second;
    REQUIRE(stopped.knn_search(queries.row(q).data(), k, idx, sq) == k);
    hits[2] += idx[0] == truth[0].second;
  }
  for (const std::size_t h : hits) CHECK(double(h) / double(queries.rows()) >= 0.95);
}

TEST_CASE("HNSW over 8-bit codes: small and empty indices, bad parameters", "[adapters][hnswlib]") {
  const auto data = c2f::test::random_rows(10, 16, 61);
  const c2f::HnswIndex small(c2f::make_view(data));
  std::size_t idx[20];
  float sq[20];
  const std::size_t n = small.knn_search(data.row(3).data(), 20, idx, sq);
  CHECK(n == 10);  // every row, each once, the query's own row first at distance 0
  CHECK(idx[0] == 3);
  CHECK(sq[0] == 0.0f);
  std::sort(idx, idx + n);
  CHECK(std::adjacent_find(idx, idx + n) == idx + n);

  const c2f::DescriptorMatrix none(0, 16);
  const c2f::HnswIndex empty(c2f::make_view(none));
  CHECK(empty.knn_search(data.row(0).data(), 3, idx, sq) == 0);
  const auto r = c2f::traits::knn_search_batch(empty, c2f::make_view(data), 3, 2);
  CHECK(std::count(r.found.begin(), r.found.end(), std::size_t(0)) == 10);

  const c2f::DescriptorMatrix one = data.topRows(1);
  const c2f::HnswIndex single(c2f::make_view(one));
  CHECK(single.knn_search(data.row(4).data(), 3, idx, sq) == 1);
  CHECK(idx[0] == 0);

  // a moved-from index is empty, the moved-to one answers
  c2f::HnswIndex from(c2f::make_view(data));
  const c2f::HnswIndex to(std::move(from));
  CHECK(to.knn_search(data.row(2).data(), 1, idx, sq) == 1);
  CHECK(idx[0] == 2);
  CHECK(from.knn_search(data.row(2).data(), 1, idx, sq) == 0);  // NOLINT(bugprone-use-after-move)
  CHECK(from.size() == 0);                                      // NOLINT(bugprone-use-after-move)

  c2f::DescriptorMatrix bad = data.topRows(1);
  bad(0, 3) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(small.knn_search(bad.data(), 1, idx, sq), Catch::Contains("NaN"));
  CHECK_THROWS_WITH(c2f::traits::knn_search_batch(small, c2f::make_view(bad), 1), Catch::Contains("query 0"));

  c2f::HnswParams p;
  p.stop_ratio = -1;
  CHECK_THROWS_WITH(c2f::HnswIndex(c2f::make_view(data), p), Catch::Contains("stop_ratio"));
  p.stop_ratio = 0.5f;  // would cut the search at the first k codes
  CHECK_THROWS_WITH(c2f::HnswIndex(c2f::make_view(data), p), Catch::Contains("stop_ratio"));
  p.stop_ratio = 0;
  p.ef_upper = 0;
  CHECK_THROWS_WITH(c2f::HnswIndex(c2f::make_view(data), p), Catch::Contains("ef_upper"));
  c2f::HnswIndex tuned(c2f::make_view(data));
  CHECK_THROWS_AS(tuned.set_ef_upper(0), c2f::invalid_argument);
  const c2f::DescriptorMatrix wide = c2f::DescriptorMatrix::Zero(1, 33026);
  CHECK_THROWS_WITH(c2f::HnswIndex(c2f::make_view(wide)), Catch::Contains("quantize"));
  c2f::HnswParams fp;
  fp.quantize = false;
  CHECK_NOTHROW(c2f::HnswIndex(c2f::make_view(wide), fp));
}

TEST_CASE("HNSW over 8-bit codes: several build threads, odd dimensions, queries outside the range, stop_ratio",
          "[adapters][hnswlib]") {
  // Several build threads make hnswlib's internal ids differ from the row indices: the returned rows
  // must still be the caller's rows (checked by exact distances against the naive k-NN). 33 columns:
  // code rows are padded so that hnswlib's link lists stay aligned (UBSan checks it).
  const auto data = c2f::test::clustered_rows(2500, 33, 25, 0.05f, 71);
  auto queries = noisy_copies(data, 120, 19, 72);
  for (Eigen::Index q = 0; q < queries.rows(); q += 4) queries.row(q) *= 3.f;  // beyond the rows' range (codes clamp)
  c2f::HnswParams p;
  p.build_threads = 3;
  const c2f::HnswIndex g(c2f::make_view(data), p);
  p.stop_ratio = 1.5f;
  const c2f::HnswIndex stopped8(c2f::make_view(data), p);
  p.ef_upper = 1;  // and hnswlib's greedy step on layer 1 instead of a candidate list (default 8)
  const c2f::HnswIndex stopped(c2f::make_view(data), p);
  const std::size_t k = 5;
  const auto batch = c2f::traits::knn_search_batch(stopped, c2f::make_view(queries), k, 2);
  const auto batch8 = c2f::traits::knn_search_batch(stopped8, c2f::make_view(queries), k, 2);
  std::size_t hit = 0, inside = 0;
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    const auto truth = c2f::test::naive_knn(data, queries.row(q).data(), k);
    std::size_t idx[k];
    float sq[k];
    REQUIRE(g.knn_search(queries.row(q).data(), k, idx, sq) == k);
    check_exact_ascending(data, queries.row(q).data(), idx, sq, k);
    if (q % 4 != 0) {
      ++inside;
      hit += idx[0] == truth[0].second;
    }
    REQUIRE(stopped.knn_search(queries.row(q).data(), k, idx, sq) == k);
    for (std::size_t j = 0; j < k; ++j) CHECK(batch.indices_of(std::size_t(q))[j] == idx[j]);
    REQUIRE(stopped8.knn_search(queries.row(q).data(), k, idx, sq) == k);
    for (std::size_t j = 0; j < k; ++j) CHECK(batch8.indices_of(std::size_t(q))[j] == idx[j]);
  }
  CHECK(double(hit) / double(inside) >= 0.95);
}

TEST_CASE("CompactGraph's visited set grows and survives the generation wrap", "[adapters][hnswlib]") {
  c2f::detail::CompactGraph::Scratch s;
  s.begin(4);
  for (std::uint32_t id = 0; id < 10000; id += 1) CHECK(s.visit(id * 7919u));  // grows past 4096 slots
  CHECK(s.visited.size() >= 16384);
  for (std::uint32_t id = 0; id < 10000; id += 97) CHECK_FALSE(s.visit(id * 7919u));
  s.begin(4);  // a new search: nothing is visited
  CHECK(s.visit(7919u));
  CHECK_FALSE(s.visit(7919u));
  s.generation = std::numeric_limits<std::uint32_t>::max();
  s.begin(4);  // wraps: the table is cleared, generation 1 again
  CHECK(s.generation == 1);
  CHECK(s.visit(7919u));
  CHECK(s.visit(0u));
  CHECK_FALSE(s.visit(0u));
}

TEST_CASE("HNSW over 8-bit codes: max_distances bounds a query's work, still finds k rows", "[adapters][hnswlib]") {
  // 30 tight clusters of 400 rows (ASan: 200): the plain ef rule computes many distances inside the
  // query's cluster. A bound of 1 (set at construction) stops the search once k rows are found: recall
  // falls. The same graph with a bound no search reaches (set afterwards) gives exactly the unbounded results.
  const auto data = c2f::test::clustered_rows(c2f::test::kSanitized ? 6000 : 12000, 48, 30, 0.05f, 81);
  const auto queries = noisy_copies(data, 150, c2f::test::kSanitized ? 39 : 79, 82);
  CHECK(c2f::HnswParams{}.max_distances == 600);
  c2f::HnswParams p;
  p.max_distances = 0;
  const c2f::HnswIndex unbounded(c2f::make_view(data), p);
  p.max_distances = 1;
  c2f::HnswIndex tight(c2f::make_view(data), p);
  const std::size_t k = 20;
  const auto a = c2f::traits::knn_search_batch(unbounded, c2f::make_view(queries), k, 2);
  const auto t = c2f::traits::knn_search_batch(tight, c2f::make_view(queries), k, 2);
  std::size_t hit_a = 0, hit_t = 0;
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    const auto truth = c2f::test::naive_knn(data, queries.row(q).data(), k);
    std::size_t idx[k];
    float sq[k];
    REQUIRE(tight.knn_search(queries.row(q).data(), k, idx, sq) == k);  // k rows despite the bound
    REQUIRE(t.found[std::size_t(q)] == k);
    check_exact_ascending(data, queries.row(q).data(), idx, sq, k);
    for (std::size_t j = 0; j < k; ++j) CHECK(t.indices_of(std::size_t(q))[j] == idx[j]);  // batch = single
    for (const auto& tr : truth) {
      hit_a += std::count(a.indices_of(std::size_t(q)), a.indices_of(std::size_t(q)) + k, tr.second) > 0;
      hit_t += std::count(idx, idx + k, tr.second) > 0;
    }
  }
  const double total = double(queries.rows()) * double(k);
  INFO("recall@20 unbounded " << double(hit_a) / total << ", max_distances 1 " << double(hit_t) / total);
  CHECK(double(hit_a) / total >= 0.95);
  CHECK(double(hit_t) < 0.9 * double(hit_a));  // the bound took effect
  tight.set_max_distances(std::numeric_limits<std::size_t>::max());
  const auto b = c2f::traits::knn_search_batch(tight, c2f::make_view(queries), k, 2);
  CHECK(a.indices == b.indices);
  CHECK(a.sq_dists == b.sq_dists);
}

TEST_CASE("A saved HNSW graph loads as a GraphIndex that answers as the built one; the same rows give the same bytes",
          "[adapters][hnswlib][graph_index]") {
  const auto data = c2f::test::clustered_rows(3000, 64, 30, 0.05f, 81);
  const auto queries = noisy_copies(data, 150, 17, 82);
  c2f::HnswParams p;
  p.ef_search = 40;  // saved with the graph: the loaded index searches with it
  p.max_distances = 300;
  const c2f::HnswIndex built(c2f::make_view(data), p), again(c2f::make_view(data), p);
  const std::vector<std::uint8_t> bytes = built.save();
  CHECK(bytes == again.save());  // one build thread: the same graph, so the same database file
  const c2f::GraphIndex loaded = c2f::GraphIndex::load(bytes, c2f::make_view(data), "test");
  CHECK(loaded.size() == 3000);
  CHECK(loaded.dim() == 64);
  CHECK(loaded.search_params().ef == 40);
  CHECK(loaded.search_params().max_distances == 300);
  const std::size_t k = 6;
  const auto a = c2f::traits::knn_search_batch(built, c2f::make_view(queries), k, 2);
  const auto b = c2f::traits::knn_search_batch(loaded, c2f::make_view(queries), k, 2);
  CHECK(a.indices == b.indices);
  CHECK(a.sq_dists == b.sq_dists);
  std::size_t hits = 0;
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    std::size_t idx[k];
    float sq[k];
    REQUIRE(loaded.knn_search(queries.row(q).data(), k, idx, sq) == k);
    CHECK(std::equal(idx, idx + k, a.indices_of(std::size_t(q))));
    hits += idx[0] == c2f::test::naive_knn(data, queries.row(q).data(), 1)[0].second;
  }
  CHECK(double(hits) / double(queries.rows()) >= 0.95);
  {  // the codes made on several threads (4,096 nodes per task): the same index as on one
    const auto rows = c2f::test::clustered_rows(9000, 8, 40, 0.05f, 83);
    const auto near = noisy_copies(rows, 200, 17, 84);
    const c2f::HnswIndex big(c2f::make_view(rows), p);
    const std::vector<std::uint8_t> saved = big.save();
    const auto one = c2f::traits::knn_search_batch(c2f::GraphIndex::load(saved, c2f::make_view(rows), "test", true, 1),
                                                   c2f::make_view(near), k, 1);
    const auto three = c2f::traits::knn_search_batch(
        c2f::GraphIndex::load(saved, c2f::make_view(rows), "test", true, 3), c2f::make_view(near), k, 1);
    const auto direct = c2f::traits::knn_search_batch(big, c2f::make_view(near), k, 1);
    CHECK(one.indices == three.indices);
    CHECK(one.sq_dists == three.sq_dists);
    CHECK(one.indices == direct.indices);
  }
  // an empty index saves and loads empty
  const c2f::DescriptorMatrix none(0, 64);
  const c2f::GraphIndex empty =
      c2f::GraphIndex::load(c2f::HnswIndex(c2f::make_view(none)).save(), c2f::make_view(none), "test");
  CHECK(empty.size() == 0);
  std::size_t idx[1];
  float sq[1];
  CHECK(empty.knn_search(queries.data(), 1, idx, sq) == 0);
  c2f::HnswParams fp;
  fp.quantize = false;
  CHECK_THROWS_WITH(c2f::HnswIndex(c2f::make_view(data), fp).save(), Catch::Contains("quantized"));
}

TEST_CASE("GraphIndex::load refuses bytes that are not the graph of these rows, and never reads out of bounds",
          "[adapters][hnswlib][graph_index]") {
  const auto data = c2f::test::clustered_rows(400, 16, 8, 0.05f, 91);
  const std::vector<std::uint8_t> good = c2f::HnswIndex(c2f::make_view(data)).save();
  const auto load = [&](const std::vector<std::uint8_t>& b) {
    return c2f::GraphIndex::load(b, c2f::make_view(data), "db.c2f");
  };
  CHECK_NOTHROW(load(good));
  auto cut = good;
  cut.pop_back();
  CHECK_THROWS_WITH(load(cut), Catch::Contains("db.c2f") && Catch::Contains("truncated"));
  auto longer = good;
  longer.push_back(0);
  CHECK_THROWS_WITH(load(longer), Catch::Contains("trailing bytes"));
  auto magic = good;
  magic[0] ^= 1;
  CHECK_THROWS_WITH(load(magic), Catch::Contains("wrong magic"));
  const c2f::DescriptorMatrix fewer = data.topRows(399);
  CHECK_THROWS_WITH(c2f::GraphIndex::load(good, c2f::make_view(fewer), "db.c2f"),
                    Catch::Contains("400 rows") && Catch::Contains("399") && Catch::Contains("train again"));
  // the first base-layer link of node 0 (after the 96-byte header and the 400 row labels) beyond the rows
  const std::size_t link0 = 96 + 4 * 400 + 4;
  auto link = good;
  const std::uint32_t beyond = 400;
  std::memcpy(link.data() + link0, &beyond, 4);
  CHECK_THROWS_WITH(load(link), Catch::Contains("corrupt stored graph") && Catch::Contains("node 0"));
  // every byte changed in turn: refused with c2f::invalid_argument, or loaded and searched (ASan checks the reads)
  std::size_t refused = 0, searched = 0, bad_rows = 0;
  const c2f::DescriptorMatrix queries = data.topRows(20);
  for (std::size_t i = 0; i < good.size(); i += i < 2000 ? 3 : 101) {  // the header and labels closely
    auto b = good;
    b[i] ^= std::uint8_t(0x5a);
    try {
      const c2f::GraphIndex g = load(b);
      const auto r = c2f::traits::knn_search_batch(g, c2f::make_view(queries), 3, 1);
      for (std::size_t q = 0; q < r.num_queries; ++q)
        for (std::size_t j = 0; j < r.found[q]; ++j) bad_rows += r.indices_of(q)[j] >= 400;
      ++searched;
    } catch (const c2f::invalid_argument&) {
      ++refused;
    }
  }
  CHECK(bad_rows == 0);
  CHECK(refused > 0);
  CHECK(searched > 0);  // a changed link id or search parameter is a graph still
}
