// The kernels that programs built for generic x86-64 (every program that links Debian's PCL) pick at run time:
// the graph's 8-bit code distance and the brute-force index's products. This file is compiled as those programs
// are (without -march=native, in c2f_tool_tests), so what it tests is the code they run.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/detail/code_dots.hpp"
#include "c2f/search/detail/compact_graph.hpp"
#include "c2f/search/detail/row_dots.hpp"
#include "c2f/search/index_traits.hpp"
#include "test_helpers.hpp"

#if defined(C2F_CODE_SQ_DIST_VARIANTS) && defined(C2F_ROW_DOTS_VARIANTS)

TEST_CASE("generic build: every 8-bit code distance variant gives the exact sums, and the widest is the one used",
          "[search][simd]") {
#ifdef __AVX2__
  WARN("this file was compiled with AVX2 enabled: code_sq_dist does not dispatch here");
#endif
  const bool avx2 = __builtin_cpu_supports("avx2"), avx512 = __builtin_cpu_supports("avx512bw");
  if (avx512)
    CHECK(c2f::detail::widest_code_sq_dist() == &c2f::detail::code_sq_dist_avx512);
  else if (avx2)
    CHECK(c2f::detail::widest_code_sq_dist() == &c2f::detail::code_sq_dist_avx2);
  else
    CHECK(c2f::detail::widest_code_sq_dist() == &c2f::detail::code_sq_dist_portable);
  std::mt19937 rng(11);
  std::vector<std::uint8_t> a(1408), b(1408);  // room for the longest code from an offset start
  for (const std::size_t dim : {0, 1, 7, 15, 16, 17, 31, 32, 33, 63, 64, 65, 127, 128, 129, 352, 1344, 1400}) {
    for (int rep = 0; rep < 20; ++rep) {
      for (std::size_t j = 0; j < a.size(); ++j) {  // extremes too: 0 against 255 in every value
        a[j] = rep == 0 ? 0 : std::uint8_t(rng() & 255u);
        b[j] = rep == 0 ? 255 : std::uint8_t(rng() & 255u);
      }
      const std::size_t oa = std::size_t(rep % 3), ob = std::size_t(rep % 5);  // unaligned starts
      std::int64_t sum = 0;                                                    // the reference, in 64 bits
      for (std::size_t j = 0; j < dim; ++j) {
        const int t = int(a[oa + j]) - int(b[ob + j]);
        sum += t * t;
      }
      if (rep == 0) REQUIRE(sum == std::int64_t(dim) * 255 * 255);
      INFO("dim " << dim << " rep " << rep);
      const std::int32_t want = std::int32_t(sum);
      CHECK(c2f::detail::code_sq_dist_portable(a.data() + oa, b.data() + ob, dim) == want);
      CHECK(c2f::detail::code_sq_dist(a.data() + oa, b.data() + ob, dim) == want);
      if (avx2) CHECK(c2f::detail::code_sq_dist_avx2(a.data() + oa, b.data() + ob, dim) == want);
      if (avx512) CHECK(c2f::detail::code_sq_dist_avx512(a.data() + oa, b.data() + ob, dim) == want);
    }
  }
}

TEST_CASE("generic build: the products' kernels against a double reference, any block shape, the same bits alone",
          "[search][simd]") {
  std::vector<std::pair<const char*, c2f::detail::RowDots>> kernels;
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("fma"))
    kernels.emplace_back("avx512", &c2f::detail::row_dots_avx512);
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
    kernels.emplace_back("avx2", &c2f::detail::row_dots_avx2);
  if (kernels.empty()) {
    WARN("skipped: the processor has neither AVX-512 nor AVX2 + FMA");
    return;
  }
  CHECK(c2f::detail::widest_row_dots() == kernels.front().second);
  for (const std::size_t d : {1, 7, 8, 15, 16, 17, 128, 352, 1344})
    for (const std::size_t nq : {1, 2, 3, 4, 5, 9, 33})
      for (const std::size_t nx : {1, 3, 4, 5, 31, 32, 33, 70}) {
        const auto q = c2f::test::random_rows(nq, d, unsigned(d * 131 + nq));
        const auto x = c2f::test::random_rows(nx, d, unsigned(d * 137 + nx + 1000));
        for (const auto& [name, dots] : kernels) {
          INFO(name << " d " << d << " nq " << nq << " nx " << nx);
          std::vector<float> g(nq * nx, -1.0f);
          dots(q.data(), nq, x.data(), nx, d, g.data());
          for (std::size_t i = 0; i < nq; ++i)
            for (std::size_t j = 0; j < nx; ++j) {
              const Eigen::VectorXd qi = q.row(Eigen::Index(i)).cast<double>().transpose();
              const Eigen::VectorXd xj = x.row(Eigen::Index(j)).cast<double>().transpose();
              const double scale = qi.cwiseAbs().dot(xj.cwiseAbs());
              REQUIRE(double(g[j * nq + i]) == Approx(qi.dot(xj)).margin(1e-6 * scale + 1e-12));
              float alone = 0.0f;  // the same pair as a block of its own: the same sum, to the bit
              dots(q.row(Eigen::Index(i)).data(), 1, x.row(Eigen::Index(j)).data(), 1, d, &alone);
              REQUIRE(alone == g[j * nq + i]);
            }
        }
      }
}

TEST_CASE(
    "generic build: BruteForceIndex through the products' kernel is exact, the same on 1 and 2 threads and "
    "for any block size",
    "[search][simd]") {
#if defined(C2F_ROW_DOTS_UNDER_ASAN) || defined(__AVX2__)
  CHECK(c2f::detail::row_dots_for_this_build() == nullptr);  // Eigen's product in these builds
#else
  CHECK(c2f::detail::row_dots_for_this_build() == c2f::detail::widest_row_dots());
#endif
  for (const std::size_t d : {128, 352, 1344}) {
    const auto data = c2f::test::clustered_rows(1100, d, 25, 0.05f, 5);
    const auto queries = c2f::test::clustered_rows(77, d, 25, 0.05f, 6);
    const c2f::BruteForceIndex index(c2f::make_view(data));
    c2f::BruteForceParams small;
    small.query_block = 3;
    small.data_block = 5;
    const c2f::BruteForceIndex blocks(c2f::make_view(data), small);
    const std::size_t k = 5;
    const auto one = c2f::traits::knn_search_batch(index, c2f::make_view(queries), k, 1);
    const auto two = c2f::traits::knn_search_batch(index, c2f::make_view(queries), k, 2);
    const auto other = c2f::traits::knn_search_batch(blocks, c2f::make_view(queries), k, 2);
    CHECK(one.indices == two.indices);
    CHECK(one.sq_dists == two.sq_dists);
    CHECK(one.indices == other.indices);
    CHECK(one.sq_dists == other.sq_dists);
    for (Eigen::Index q = 0; q < queries.rows(); ++q) {
      const auto ref = c2f::test::naive_knn(data, queries.row(q).data(), k);
      REQUIRE(one.found[std::size_t(q)] == k);
      for (std::size_t j = 0; j < k; ++j)
        CHECK(one.sq_dists_of(std::size_t(q))[j] == Approx(ref[j].first).epsilon(1e-5).margin(1e-6));
    }
  }
}

TEST_CASE("generic build: the 7-bit codes' products are the exact integer sums, any block shape", "[search][simd]") {
  const c2f::detail::CodeDots dots = c2f::detail::code_dots_for_this_cpu();
  if (!dots) {
    WARN("skipped: the processor has no AVX-512 VNNI (BruteForceIndex ranks by float products there)");
    return;
  }
  std::mt19937 rng(5);
  for (const std::size_t d : {1, 15, 16, 17, 64, 1344}) {  // the codes: clamped, rounded halves to even, zero padded
    std::vector<float> x(d);
    for (std::size_t t = 0; t < d; ++t) x[t] = t % 5 == 0 ? float(t % 300) * 0.5f - 10.0f : float(rng() % 1000) * 0.2f;
    std::vector<std::uint8_t> codes(c2f::detail::code_row_bytes(d), 255);
    c2f::detail::encode_row(x.data(), d, 1.0f, codes.data());
    const auto [lo, hi] = c2f::detail::min_max(x.data(), d);
    CHECK(lo == *std::min_element(x.begin(), x.end()));
    CHECK(hi == *std::max_element(x.begin(), x.end()));
    for (std::size_t t = 0; t < codes.size(); ++t) {
      INFO("d " << d << " value " << t);
      REQUIRE(codes[t] == (t < d ? c2f::detail::code_of(x[t], 1.0f) : 0));
    }
  }
  CHECK(c2f::detail::code_of(2.5f, 1.0f) == 2);
  CHECK(c2f::detail::code_of(3.5f, 1.0f) == 4);
  CHECK(c2f::detail::code_of(-1.0f, 1.0f) == 0);
  CHECK(c2f::detail::code_of(200.0f, 1.0f) == 127);
  for (const std::size_t d : {1, 63, 64, 65, 128, 352, 1344})
    for (const std::size_t nq : {1, 3, 4, 5, 33})
      for (const std::size_t nx : {1, 4, 5, 31, 32, 33, 70}) {
        const std::size_t bytes = c2f::detail::code_row_bytes(d);
        std::vector<std::uint8_t> q(nq * bytes, 0), x(nx * bytes, 0);
        for (std::size_t i = 0; i < nq; ++i)  // the first row all 127: the largest sums
          for (std::size_t t = 0; t < d; ++t) q[i * bytes + t] = i == 0 ? 127 : std::uint8_t(rng() % 128);
        for (std::size_t j = 0; j < nx; ++j)
          for (std::size_t t = 0; t < d; ++t) x[j * bytes + t] = j == 0 ? 127 : std::uint8_t(rng() % 128);
        std::vector<std::int32_t> want(nq * nx), got(nq * nx, -1);
        c2f::detail::code_dots_scalar(q.data(), nq, x.data(), nx, bytes, want.data());
        dots(q.data(), nq, x.data(), nx, bytes, got.data());
        INFO("d " << d << " nq " << nq << " nx " << nx);
        CHECK(want[0] == std::int32_t(d) * 127 * 127);
        CHECK(got == want);
      }
}

TEST_CASE(
    "generic build: BruteForceIndex's quantized ranking returns the exact neighbours but where rows crowd, and "
    "the float ranking for negative values",
    "[search][simd]") {
  const std::size_t k = GENERATE(1, 5);
  const std::size_t d = GENERATE(128, 1344);
  const c2f::DescriptorMatrix data = c2f::test::clustered_rows(1100, d, 25, 0.05f, 5).cwiseAbs();
  const c2f::DescriptorMatrix queries = c2f::test::clustered_rows(200, d, 25, 0.05f, 6).cwiseAbs();
  const c2f::BruteForceIndex exact(c2f::make_view(data));
  c2f::BruteForceParams qp;
  qp.quantized_ranking = true;
  qp.query_block = 7;  // tasks of other sizes than the exact index's: the ranking is per query
  const c2f::BruteForceIndex coded(c2f::make_view(data), qp);
  const auto want = c2f::traits::knn_search_batch(exact, c2f::make_view(queries), k, 2);
  const auto one = c2f::traits::knn_search_batch(coded, c2f::make_view(queries), k, 1);
  const auto two = c2f::traits::knn_search_batch(coded, c2f::make_view(queries), k, 2);
  CHECK(one.indices == two.indices);
  CHECK(one.sq_dists == two.sq_dists);
  std::size_t same = 0;
  for (std::size_t q = 0; q < std::size_t(queries.rows()); ++q) {
    REQUIRE(one.found[q] == k);
    bool equal = true;
    for (std::size_t j = 0; j < k; ++j) {
      const std::size_t row = one.indices_of(q)[j];  // every distance returned is the row's exact one
      CHECK(one.sq_dists_of(q)[j] == (data.row(Eigen::Index(row)) - queries.row(Eigen::Index(q))).squaredNorm());
      equal = equal && row == want.indices_of(q)[j];
    }
    same += equal;
  }
  INFO("k " << k << " d " << d << ": " << same << " of " << queries.rows() << " queries the exact neighbours");
  CHECK(double(same) >= 0.95 * double(queries.rows()));
  if (!c2f::detail::code_dots_for_this_cpu()) CHECK(one.indices == want.indices);  // the float ranking
  c2f::DescriptorMatrix negative = queries;
  negative(0, 0) = -0.5f;  // one negative value: the codes cannot hold it, every query is ranked by floats
  const auto a = c2f::traits::knn_search_batch(coded, c2f::make_view(negative), k, 2);
  const auto b = c2f::traits::knn_search_batch(exact, c2f::make_view(negative), k, 2);
  CHECK(a.indices == b.indices);
  CHECK(a.sq_dists == b.sq_dists);
  negative(0, 0) = std::numeric_limits<float>::quiet_NaN();  // a NaN query: the float ranking too, which finds none
  const auto n_coded = c2f::traits::knn_search_batch(coded, c2f::make_view(negative), k, 2);
  const auto n_exact = c2f::traits::knn_search_batch(exact, c2f::make_view(negative), k, 2);
  CHECK(n_coded.found == n_exact.found);
  CHECK(n_coded.found[0] == 0);
  CHECK(std::vector<std::size_t>(n_coded.indices.begin() + std::ptrdiff_t(k), n_coded.indices.end()) ==
        std::vector<std::size_t>(n_exact.indices.begin() + std::ptrdiff_t(k), n_exact.indices.end()));
}

#endif
