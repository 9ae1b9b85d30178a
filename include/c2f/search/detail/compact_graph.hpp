#pragma once
/// @file
/// The read-only search structure behind HnswIndex's default mode: an HNSW graph frozen into one
/// compact block per node (its base-layer links and an 8-bit code of its row, 512 B for SHOT),
/// stored in breadth-first order of the base layer so that nodes linked to each other lie close in
/// memory; the upper layers in a separate small store; the float rows kept for exact re-ranking.
/// Independent of hnswlib: the graph is handed over through CompactGraphSource.
///
/// Search: greedy descent through the upper layers, then the usual best-first beam search with a
/// candidate list of `ef` on the base layer over the codes (optionally ended after a number of
/// distance computations, as FLANN's `checks` bound a query's work), then the best k + rerank_extra
/// candidates re-ranked by exact squared L2. A batch first descends every query, sorts the queries
/// by the node they reached and searches them in that order, so that queries that land in the same
/// region follow each other and find its nodes in cache. Each query's result is the same as from a
/// single search: only the order of the work changes.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <functional>
#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#endif
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "c2f/core/detail/huge_pages.hpp"
#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"

namespace c2f::detail {

/// The loop of code_sq_dist, compiled for the instruction set the including file is compiled for.
inline std::int32_t code_sq_dist_portable(const std::uint8_t* a, const std::uint8_t* b, std::size_t dim) {
  std::int32_t acc = 0;
  for (std::size_t j = 0; j < dim; ++j) {
    const std::int32_t t = std::int32_t(a[j]) - std::int32_t(b[j]);
    acc += t * t;
  }
  return acc;
}

// The same sums with AVX2 and with AVX-512BW intrinsics (GCC and Clang on x86-64): programs built for generic
// x86-64 (the default, and every program that links Debian's PCL) call the widest the processor runs. The sums are
// of integers, so every variant gives the same distances. A file compiled with AVX2 enabled (-march=native) keeps
// the loop above, which the compiler vectorises for it. (Inline functions are compiled per file: a program should
// not mix files built with and without AVX2, for these as for Eigen's.)
#if defined(__GNUC__) && defined(__x86_64__)
#define C2F_CODE_SQ_DIST_VARIANTS 1
__attribute__((target("avx2"))) inline std::int32_t code_sq_dist_avx2(const std::uint8_t* a, const std::uint8_t* b,
                                                                      std::size_t dim) {
  __m256i acc = _mm256_setzero_si256();
  std::size_t j = 0;
  for (; j + 16 <= dim; j += 16) {  // 16 codes widened to 16 bits; madd sums the squares in pairs into 32 bits
    const __m256i x = _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(a + j)));
    const __m256i y = _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(b + j)));
    const __m256i d = _mm256_sub_epi16(x, y);
    acc = _mm256_add_epi32(acc, _mm256_madd_epi16(d, d));
  }
  alignas(32) std::int32_t lanes[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(lanes), acc);
  std::int32_t sum = 0;
  for (const std::int32_t l : lanes) sum += l;
  return sum + code_sq_dist_portable(a + j, b + j, dim - j);
}
__attribute__((target("avx512f,avx512bw"))) inline std::int32_t code_sq_dist_avx512(const std::uint8_t* a,
                                                                                    const std::uint8_t* b,
                                                                                    std::size_t dim) {
  __m512i acc = _mm512_setzero_si512();
  std::size_t j = 0;
  for (; j + 32 <= dim; j += 32) {
    const __m512i x = _mm512_cvtepu8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(a + j)));
    const __m512i y = _mm512_cvtepu8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(b + j)));
    const __m512i d = _mm512_sub_epi16(x, y);
    acc = _mm512_add_epi32(acc, _mm512_madd_epi16(d, d));
  }
  alignas(64) std::int32_t lanes[16];
  _mm512_store_si512(lanes, acc);
  std::int32_t sum = 0;
  for (const std::int32_t l : lanes) sum += l;
  return sum + code_sq_dist_portable(a + j, b + j, dim - j);
}
using CodeSqDist = std::int32_t (*)(const std::uint8_t*, const std::uint8_t*, std::size_t);
/// The widest variant this processor runs.
inline CodeSqDist widest_code_sq_dist() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512bw")) return &code_sq_dist_avx512;
  if (__builtin_cpu_supports("avx2")) return &code_sq_dist_avx2;
  return &code_sq_dist_portable;
}
#endif

/// Squared L2 between two 8-bit codes (exact in int32 for up to 33025 dimensions).
inline std::int32_t code_sq_dist(const std::uint8_t* a, const std::uint8_t* b, std::size_t dim) {
#if defined(C2F_CODE_SQ_DIST_VARIANTS) && !defined(__AVX2__)
  static const CodeSqDist fn = widest_code_sq_dist();
  return fn(a, b, dim);
#else
  return code_sq_dist_portable(a, b, dim);
#endif
}

/// One affine map of every value to 0..255 (the same for all dimensions, so code distances stay
/// proportional to L2 up to rounding).
struct CodeBook {
  float lo = 0, scale = 1;  ///< code = round((x - lo) * scale), clamped to [0, 255]

  static CodeBook fit(const float* data, std::size_t count) {
    CodeBook c;
    if (count == 0) return c;
    const auto [mn, mx] = std::minmax_element(data, data + count);
    c.lo = *mn;
    const double range = double(*mx) - double(*mn);  // in double: a float range may overflow
    const double scale = range > 0 ? 255.0 / range : 1.0;
    c.scale = float(std::min(scale, double(std::numeric_limits<float>::max())));  // a denormal range
    return c;
  }
  /// Rounded half up, clamped; NaN gives 0. Written without a branch or a libm call, so that the compiler vectorises
  /// it (it runs over every row of a database at load): (x - lo) * scale + 0.5 clamped to [0, 255] and truncated,
  /// which is round-half-up of the value in range, 255 from 254.5 on and 0 up to 0.
  void encode(const float* x, std::size_t dim, std::uint8_t* out) const {
    for (std::size_t j = 0; j < dim; ++j) {
      const float v = (x[j] - lo) * scale + 0.5f;
      out[j] = std::uint8_t(std::int32_t(std::min(255.0f, std::max(0.0f, v))));  // max(0, NaN) is 0
    }
  }
};

/// What CompactGraph needs from a built HNSW graph (internal ids 0..n-1).
struct CompactGraphSource {
  std::size_t n = 0, dim = 0;
  std::size_t degree0 = 0, degree = 0;  ///< most links per node on the base layer / on upper layers
  std::uint32_t entry = 0;
  int max_level = 0;
  std::function<int(std::uint32_t)> level;                                      ///< top layer of a node
  std::function<const std::uint32_t*(std::uint32_t, int, std::size_t&)> links;  ///< (node, layer) -> ids, count
  std::function<const std::uint8_t*(std::uint32_t)> code;                       ///< node -> its code (dim bytes)
  std::function<std::size_t(std::uint32_t)> row;                                ///< node -> the caller's row index
};

namespace graph_bytes {
inline constexpr char magic[8] = {'C', '2', 'F', 'G', 'R', 'A', 'P', 'H'};
inline constexpr std::uint32_t version = 1;

struct Out {
  std::vector<std::uint8_t> buf;
  template <class T>
  void pod(const T& v) {
    const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
    buf.insert(buf.end(), p, p + sizeof(T));
  }
};

/// Reads from bytes that may be anything: every read is checked against the end.
class In {
 public:
  In(const std::uint8_t* p, std::size_t n, const std::string& what) : p_(p), end_(p + n), what_(what) {}
  template <class T>
  T pod() {
    need(1, sizeof(T));
    T v;
    std::memcpy(&v, p_, sizeof(T));
    p_ += sizeof(T);
    return v;
  }
  /// `count` u32 values into `out` (checked against the bytes left; allocate only after need())
  void u32s(std::uint32_t* out, std::uint64_t count) {
    need(count, 4);
    if (count > 0) std::memcpy(out, p_, std::size_t(count) * 4);
    p_ += std::size_t(count) * 4;
  }
  const std::uint8_t* take(std::size_t n) {
    need(n, 1);
    p_ += n;
    return p_ - n;
  }
  void need(std::uint64_t count, std::uint64_t each) const {
    require(count <= std::uint64_t(end_ - p_) / each, what_, ": the stored graph is truncated");
  }
  bool done() const { return p_ == end_; }
  template <class... Parts>
  void check(bool ok, const Parts&... parts) const {
    require(ok, what_, ": corrupt stored graph (", parts..., ")");
  }

 private:
  const std::uint8_t* p_;
  const std::uint8_t* end_;
  const std::string& what_;
};
}  // namespace graph_bytes

class CompactGraph {
 public:
  CompactGraph() = default;

  /// Freezes `src`; `rows` are the caller's float rows (row r is src.row(node)'s data). With
  /// `huge_pages` the node blocks are asked for transparent huge pages (Linux) before they are written.
  CompactGraph(const CompactGraphSource& src, DescriptorView rows, const CodeBook& book, bool huge_pages = false)
      : n_(src.n), dim_(src.dim), degree0_(src.degree0), degree_(src.degree), max_level_(src.max_level), book_(book) {
    require(n_ < kNone, "CompactGraph: at most 2^32 - 2 rows");
    if (n_ == 0) return;
    // Breadth-first order of the base layer from the entry point (then any node not reached).
    std::vector<std::uint32_t> order;
    order.reserve(n_);
    std::vector<std::uint32_t> to_compact(n_, kNone);
    auto visit_from = [&](std::uint32_t start) {
      if (to_compact[start] != kNone) return;
      to_compact[start] = std::uint32_t(order.size());
      order.push_back(start);
      for (std::size_t head = order.size() - 1; head < order.size(); ++head) {
        std::size_t count = 0;
        const std::uint32_t* l = src.links(order[head], 0, count);
        for (std::size_t i = 0; i < count; ++i)
          if (to_compact[l[i]] == kNone) {
            to_compact[l[i]] = std::uint32_t(order.size());
            order.push_back(l[i]);
          }
      }
    };
    visit_from(src.entry);
    for (std::size_t v = 0; v < n_; ++v) visit_from(std::uint32_t(v));

    allocate(huge_pages);
    label_.resize(n_);
    owned_ = rows;  // the caller's rows need not outlive the graph
    rows_ = owned_.data();
    slot_.assign(n_, kNone);
    for (std::uint32_t c = 0; c < n_; ++c) {
      const std::uint32_t v = order[c];
      std::size_t count = 0;
      const std::uint32_t* l = src.links(v, 0, count);
      std::uint32_t* dst = links0(c);
      dst[0] = std::uint32_t(std::min(count, degree0_));
      for (std::size_t i = 0; i < dst[0]; ++i) dst[1 + i] = to_compact[l[i]];
      std::memcpy(mutable_code(c), src.code(v), dim_);
      const std::size_t r = src.row(v);
      require(r < kNone, "CompactGraph: row index ", r, " beyond 2^32 - 2");
      label_[c] = std::uint32_t(r);
      const int top = src.level(v);
      if (top > 0) {
        slot_[c] = std::uint32_t(upper_offset_.size());
        upper_offset_.push_back(upper_links_.size());
        upper_codes_.insert(upper_codes_.end(), src.code(v), src.code(v) + dim_);
        for (int lv = 1; lv <= top; ++lv) {
          const std::uint32_t* u = src.links(v, lv, count);
          count = std::min(count, degree_);
          upper_links_.push_back(std::uint32_t(count));
          for (std::size_t i = 0; i < degree_; ++i) upper_links_.push_back(i < count ? to_compact[u[i]] : 0);
        }
      }
    }
    entry_ = to_compact[src.entry];
  }

  std::size_t size() const { return n_; }
  std::size_t dim() const { return dim_; }

  struct SearchParams;
  /// The graph and the search parameters as bytes (native byte order, as the database file): what load()
  /// reads back. The float rows are not in it (the caller stores them); nor are the codes, which the
  /// code book makes again from the rows. About 4 (2 + degree0) bytes per row.
  std::vector<std::uint8_t> save(const SearchParams& p) const;
  /// The graph that save() wrote, over the same `rows` (row r of the caller's rows is row r there; they are not
  /// copied, so they must outlive the graph and stay in place), with
  /// the search parameters it was saved with in `p`. Every id, count and layer is checked, so that bytes
  /// from an untrusted file can at worst be refused, never searched out of bounds.
  /// The rows' codes are made on `threads` threads (0: every core; the same codes on any number).
  /// @throws c2f::invalid_argument naming `what` and the fault (rows that are not the graph's: "train again")
  static CompactGraph load(const std::uint8_t* data, std::size_t size, DescriptorView rows, SearchParams& p,
                           bool huge_pages, const std::string& what, std::size_t threads = 1);

  CompactGraph(CompactGraph&& o) noexcept { *this = std::move(o); }
  CompactGraph& operator=(CompactGraph&& o) noexcept {
    if (this == &o) return *this;
    n_ = std::exchange(o.n_, 0);  // a moved-from graph is empty, not dangling
    dim_ = o.dim_, degree0_ = o.degree0_, degree_ = o.degree_, links_bytes_ = o.links_bytes_, stride_ = o.stride_;
    max_level_ = o.max_level_, entry_ = o.entry_, book_ = o.book_;
    base_ = std::move(o.base_);
    level0_ = std::exchange(o.level0_, nullptr);
    label_ = std::move(o.label_), slot_ = std::move(o.slot_), upper_offset_ = std::move(o.upper_offset_);
    upper_links_ = std::move(o.upper_links_), upper_codes_ = std::move(o.upper_codes_);
    owned_ = std::move(o.owned_);  // the buffer moves: rows_ may point into it
    o.owned_.resize(0, 0);         // Eigen's move assignment swaps
    rows_ = std::exchange(o.rows_, nullptr);
    return *this;
  }
  CompactGraph(const CompactGraph&) = delete;
  CompactGraph& operator=(const CompactGraph&) = delete;

  /// Per-thread working memory of a search.
  struct Scratch {
    using Pair = std::pair<std::int32_t, std::uint32_t>;
    std::vector<Pair> top, cand, topk;   // max-heap of the ef best, min-heap of candidates, max-heap of the k best
    std::vector<std::uint64_t> visited;  // open addressing: (generation << 32) | id
    std::uint32_t generation = 0;
    std::size_t used = 0;
    std::vector<std::uint8_t> code;
    std::vector<std::uint32_t> fresh, seeds;
    std::vector<std::pair<float, std::uint32_t>> exact;

    void begin(std::size_t dim) {
      code.resize(dim);
      if (visited.empty()) visited.assign(4096, 0);
      if (++generation == 0) {  // wrapped: forget every old generation
        std::fill(visited.begin(), visited.end(), 0);
        generation = 1;
      }
      used = 0;
      top.clear(), cand.clear(), topk.clear();
    }
    /// true when `id` was not visited yet in this search
    bool visit(std::uint32_t id) {
      if (2 * (used + 1) > visited.size()) grow();
      const std::uint64_t tag = std::uint64_t(generation) << 32, mask = visited.size() - 1;
      for (std::uint64_t h = (std::uint64_t(id) * 0x9E3779B97F4A7C15ull) >> 32 & mask;; h = (h + 1) & mask) {
        const std::uint64_t e = visited[h];
        if ((e & ~0xFFFFFFFFull) != tag) {
          visited[h] = tag | id;
          ++used;
          return true;
        }
        if (std::uint32_t(e) == id) return false;
      }
    }

   private:
    void grow() {
      std::vector<std::uint64_t> old(visited.size() * 2, 0);
      old.swap(visited);
      const std::uint64_t tag = std::uint64_t(generation) << 32;
      used = 0;
      for (const std::uint64_t e : old)
        if ((e & ~0xFFFFFFFFull) == tag) {
          const std::uint64_t mask = visited.size() - 1;
          std::uint64_t h = (std::uint64_t(std::uint32_t(e)) * 0x9E3779B97F4A7C15ull) >> 32 & mask;
          while ((visited[h] & ~0xFFFFFFFFull) == tag) h = (h + 1) & mask;
          visited[h] = e;
          ++used;
        }
    }
  };

  struct SearchParams {
    std::size_t ef = 64, rerank_extra = 8;
    std::size_t ef_upper = 1;  ///< candidate list on layer 1; its nodes all start the base-layer search
    float stop_ratio = 0;      ///< > 0: also stop beyond stop_ratio x the k-th best squared code distance
    /// > 0: no further expansion once this many base-layer distances were computed (k found at least)
    std::size_t max_distances = 0;
  };

 private:
  /// Best-first beam search over one layer from the (already visited) nodes `starts`: s.top ends
  /// as a max-heap of the `ef` nearest found (squared code distance to `q`). Nodes are inserted while
  /// closer than the ef-th best; candidates are expanded up to it and, with stop_ratio >= 1, up to
  /// stop_ratio x the k-th best; with budget > 0, only while fewer than `budget` distances were
  /// computed or fewer than k nodes found. `links(node)` gives count + ids, `code_of(node)` its code.
  template <class Links, class CodeOf>
  void beam(const std::uint8_t* q, std::size_t ef, std::size_t k, float stop_ratio, std::size_t budget, Scratch& s,
            const std::uint32_t* starts, std::size_t num_starts, Links&& links, CodeOf&& code_of) const {
    using Pair = Scratch::Pair;
    const auto greater = std::greater<Pair>();
    s.top.clear(), s.cand.clear(), s.topk.clear();
    std::int32_t bound = std::numeric_limits<std::int32_t>::max();  // insert below it: the ef-th best once full
    double stop = std::numeric_limits<double>::infinity();          // expand candidates up to it
    const bool ratio = stop_ratio > 0 && k > 0;
    auto offer = [&](std::int32_t d, std::uint32_t v) {
      if (d >= bound) return;
      s.cand.emplace_back(d, v);
      std::push_heap(s.cand.begin(), s.cand.end(), greater);
      s.top.emplace_back(d, v);
      std::push_heap(s.top.begin(), s.top.end());
      if (s.top.size() > ef) {
        std::pop_heap(s.top.begin(), s.top.end());
        s.top.pop_back();
      }
      if (ratio && (s.topk.size() < k || d < s.topk.front().first)) {
        s.topk.emplace_back(d, v);
        std::push_heap(s.topk.begin(), s.topk.end());
        if (s.topk.size() > k) {
          std::pop_heap(s.topk.begin(), s.topk.end());
          s.topk.pop_back();
        }
      }
      if (s.top.size() >= ef) bound = s.top.front().first;
      stop = double(bound);
      if (ratio && s.topk.size() >= k) stop = std::min(stop, double(stop_ratio) * double(s.topk.front().first));
    };
    for (std::size_t i = 0; i < num_starts; ++i) offer(code_sq_dist(q, code_of(starts[i]), dim_), starts[i]);
    s.fresh.resize(std::max(degree0_, degree_));
    std::uint32_t* fresh = s.fresh.data();
    std::size_t computed = num_starts;
    if (budget == 0) budget = std::numeric_limits<std::size_t>::max();
    while (!s.cand.empty() && double(s.cand.front().first) <= stop && (computed < budget || s.top.size() < k)) {
      std::pop_heap(s.cand.begin(), s.cand.end(), greater);
      const std::uint32_t c = s.cand.back().second;
      s.cand.pop_back();
      const std::uint32_t* l = links(c);
      std::size_t m = 0;
      for (std::uint32_t i = 0; i < l[0]; ++i)
        if (s.visit(l[1 + i])) {
          fresh[m++] = l[1 + i];
          prefetch(code_of(l[1 + i]), dim_);
        }
      for (std::size_t i = 0; i < m; ++i) offer(code_sq_dist(q, code_of(fresh[i]), dim_), fresh[i]);
      computed += m;
    }
  }

  /// Code of the query into s.code, then the nodes the upper layers lead it to into s.seeds, best
  /// first: greedy on the layers above 1, a beam of `ef_upper` nodes on layer 1 (greedy when 1).
  void descend(const float* query, std::size_t ef_upper, Scratch& s) const {
    s.begin(dim_);
    book_.encode(query, dim_, s.code.data());
    const std::uint8_t* q = s.code.data();
    std::uint32_t cur = entry_;
    s.seeds.assign(1, cur);
    if (max_level_ <= 0 || slot_[cur] == kNone) return;
    std::int32_t cur_d = code_sq_dist(q, upper_code(slot_[cur]), dim_);
    const int last_greedy = ef_upper > 1 ? 2 : 1;
    for (int lv = max_level_; lv >= last_greedy; --lv) {
      for (bool changed = true; changed;) {
        changed = false;
        const std::uint32_t* l = upper_list(slot_[cur], lv);
        for (std::uint32_t i = 0; i < l[0]; ++i) {
          const std::uint32_t v = l[1 + i];
          const std::int32_t d = code_sq_dist(q, upper_code(slot_[v]), dim_);
          if (d < cur_d) cur_d = d, cur = v, changed = true;
        }
      }
    }
    s.seeds[0] = cur;
    if (last_greedy == 1) return;
    s.visit(cur);
    beam(
        q, ef_upper, 0, 0, 0, s, &cur, 1, [&](std::uint32_t c) { return upper_list(slot_[c], 1); },
        [&](std::uint32_t v) { return upper_code(slot_[v]); });
    std::sort_heap(s.top.begin(), s.top.end());
    s.seeds.clear();
    for (const Scratch::Pair& t : s.top) s.seeds.push_back(t.second);
  }

  /// The k nearest rows from the distinct nodes `seeds` (s.code must hold the query's code: descend()
  /// leaves it there); ascending exact squared L2, ties by row index. Returns how many were written.
  std::size_t search_from(const std::uint32_t* seeds, std::size_t num_seeds, const float* query, std::size_t k,
                          const SearchParams& p, Scratch& s, std::size_t* out_indices, float* out_sq_dists) const {
    s.begin(dim_);                                                  // a new search: keeps the code and the seeds
    for (std::size_t i = 0; i < num_seeds; ++i) s.visit(seeds[i]);  // distinct: descend()'s beam result
    beam(
        s.code.data(), std::max(p.ef, k), k, p.stop_ratio, p.max_distances, s, seeds, num_seeds,
        [&](std::uint32_t c) { return links0(c); }, [&](std::uint32_t v) { return code(v); });
    // Re-rank the best candidates by exact distance.
    const std::size_t keep = std::min(s.top.size(), k + p.rerank_extra);
    std::sort_heap(s.top.begin(), s.top.end());  // ascending code distance
    s.exact.clear();
    const Eigen::Map<const Eigen::RowVectorXf> qv(query, Eigen::Index(dim_));
    for (std::size_t i = 0; i < keep; ++i) {
      const std::uint32_t v = s.top[i].second;
      const Eigen::Map<const Eigen::RowVectorXf> row(row_of(label_[v]), Eigen::Index(dim_));
      s.exact.emplace_back((row - qv).squaredNorm(), label_[v]);
    }
    std::sort(s.exact.begin(), s.exact.end());
    const std::size_t n = std::min(k, s.exact.size());
    for (std::size_t i = 0; i < n; ++i) {
      out_sq_dists[i] = s.exact[i].first;
      out_indices[i] = s.exact[i].second;
    }
    return n;
  }

 public:
  /// The k nearest rows of one query (see search_from()).
  std::size_t knn_search(const float* query, std::size_t k, const SearchParams& p, std::size_t* out_indices,
                         float* out_sq_dists) const {
    if (n_ == 0) return 0;
    Scratch& s = scratch();
    descend(query, p.ef_upper, s);
    return search_from(s.seeds.data(), s.seeds.size(), query, k, p, s, out_indices, out_sq_dists);
  }

  /// Many queries: descend all, sort by the node reached, search in that order in contiguous
  /// shares per thread. Rows of the outputs are padded by the caller.
  void knn_search_batch(DescriptorView queries, std::size_t k, const SearchParams& p, std::size_t* out_indices,
                        float* out_sq_dists, std::size_t* out_found, std::size_t num_threads) const {
    const std::size_t nq = std::size_t(queries.rows());
    if (n_ == 0) {
      std::fill(out_found, out_found + nq, std::size_t(0));
      return;
    }
    std::vector<std::pair<std::uint32_t, std::size_t>> order(nq);  // (best start node, query)
    const std::size_t width = std::max<std::size_t>(1, std::min(p.ef_upper, upper_offset_.size()));
    std::vector<std::uint32_t> seeds(nq * width);
    std::vector<std::size_t> num_seeds(nq);
    const std::size_t block = 32;
    parallel_for((nq + block - 1) / block, num_threads, [&](std::size_t b) {
      Scratch& s = scratch();
      for (std::size_t q = b * block; q < std::min(nq, (b + 1) * block); ++q) {
        descend(queries.row(Eigen::Index(q)).data(), p.ef_upper, s);
        num_seeds[q] = std::min(width, s.seeds.size());
        std::copy(s.seeds.begin(), s.seeds.begin() + std::ptrdiff_t(num_seeds[q]),
                  seeds.begin() + std::ptrdiff_t(q * width));
        order[q] = {s.seeds.front(), q};
      }
    });
    std::sort(order.begin(), order.end());
    const std::size_t shares = std::max<std::size_t>(1, std::min(resolve_threads(num_threads), nq));
    parallel_for(shares, shares, [&](std::size_t t) {
      Scratch& s = scratch();
      for (std::size_t j = nq * t / shares; j < nq * (t + 1) / shares; ++j) {
        const std::size_t q = order[j].second;
        const float* query = queries.row(Eigen::Index(q)).data();
        s.code.resize(dim_);
        book_.encode(query, dim_, s.code.data());
        out_found[q] = search_from(seeds.data() + q * width, num_seeds[q], query, k, p, s, out_indices + q * k,
                                   out_sq_dists + q * k);
      }
    });
  }

 private:
  static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();

  static Scratch& scratch() {
    static thread_local Scratch s;
    return s;
  }
  static void prefetch([[maybe_unused]] const std::uint8_t* p, [[maybe_unused]] std::size_t len) {
#if defined(__GNUC__) || defined(__clang__)
    const auto first = reinterpret_cast<std::uintptr_t>(p) & ~std::uintptr_t(63);
    for (std::uintptr_t a = first; a < reinterpret_cast<std::uintptr_t>(p) + len; a += 64)
      __builtin_prefetch(reinterpret_cast<const void*>(a));
#endif
  }

  void load_base_layer(graph_bytes::In& in, bool huge_pages);  // load(): rows, links (checked)
  void load_upper_layers(graph_bytes::In& in);                 // load(): layers above 0 (checked)
  /// The node blocks (n_ x stride_, zeroed; links0(), code()), with `huge_pages` advised before their first write.
  void allocate(bool huge_pages) {
    links_bytes_ = 4 * (1 + degree0_);
    stride_ = (links_bytes_ + dim_ + 63) / 64 * 64;
    const std::size_t bytes = n_ * stride_, huge = std::size_t(2) << 20;
    const std::size_t align = huge_pages && bytes >= huge ? huge : 64;
    base_.reset(new std::uint8_t[bytes + align]);  // not value-initialised: advised first, then zeroed
    level0_ = base_.get() + (align - reinterpret_cast<std::uintptr_t>(base_.get()) % align) % align;
    if (align == huge) advise_huge_pages(level0_, bytes);
    std::memset(level0_, 0, bytes);
  }
  /// After label_ and the blocks' links are in place: the float rows in compact order, the codes of
  /// the blocks and of the upper layers from them.
  void fill_rows_and_codes(DescriptorView rows, std::size_t threads) {
    rows_ = rows.data();                 // not copied: the caller keeps them (GraphIndex)
    constexpr std::size_t chunk = 4096;  // nodes per task
    parallel_for((n_ + chunk - 1) / chunk, threads, [&](std::size_t t) {
      for (std::size_t c = t * chunk; c < std::min(n_, (t + 1) * chunk); ++c)
        book_.encode(row_of(label_[c]), dim_, mutable_code(std::uint32_t(c)));
    });
    upper_codes_.clear();
    for (std::uint32_t c = 0; c < n_; ++c)
      if (slot_[c] != kNone) upper_codes_.insert(upper_codes_.end(), code(c), code(c) + dim_);
  }

  const float* row_of(std::uint32_t r) const { return rows_ + std::size_t(r) * dim_; }
  std::uint32_t* links0(std::uint32_t c) const {
    return reinterpret_cast<std::uint32_t*>(level0_ + std::size_t(c) * stride_);
  }
  const std::uint8_t* code(std::uint32_t c) const { return level0_ + std::size_t(c) * stride_ + links_bytes_; }
  std::uint8_t* mutable_code(std::uint32_t c) { return level0_ + std::size_t(c) * stride_ + links_bytes_; }
  const std::uint8_t* upper_code(std::uint32_t slot) const { return upper_codes_.data() + std::size_t(slot) * dim_; }
  const std::uint32_t* upper_list(std::uint32_t slot, int level) const {
    return upper_links_.data() + upper_offset_[slot] + std::size_t(level - 1) * (1 + degree_);
  }

  std::size_t n_ = 0, dim_ = 0, degree0_ = 0, degree_ = 0, links_bytes_ = 0, stride_ = 0;
  int max_level_ = 0;
  std::uint32_t entry_ = 0;
  CodeBook book_;
  std::unique_ptr<std::uint8_t[]> base_;
  std::uint8_t* level0_ = nullptr;
  std::vector<std::uint32_t> label_, slot_, upper_links_;
  std::vector<std::size_t> upper_offset_;
  std::vector<std::uint8_t> upper_codes_;
  DescriptorMatrix owned_;       ///< the rows when the graph keeps its own copy (built from a source)
  const float* rows_ = nullptr;  ///< the float rows in the caller's order: owned_, or the caller's (load())
};

inline std::vector<std::uint8_t> CompactGraph::save(const SearchParams& p) const {
  graph_bytes::Out o;
  o.buf.insert(o.buf.end(), graph_bytes::magic, graph_bytes::magic + 8);
  o.pod(graph_bytes::version);
  o.pod(std::uint64_t(n_)), o.pod(std::uint64_t(dim_)), o.pod(std::uint64_t(degree0_)), o.pod(std::uint64_t(degree_));
  o.pod(std::int32_t(max_level_)), o.pod(entry_), o.pod(book_.lo), o.pod(book_.scale);
  o.pod(std::uint64_t(p.ef)), o.pod(std::uint64_t(p.rerank_extra)), o.pod(std::uint64_t(p.ef_upper));
  o.pod(std::uint64_t(p.max_distances)), o.pod(p.stop_ratio);
  for (const std::uint32_t l : label_) o.pod(l);
  for (std::uint32_t c = 0; c < n_; ++c)
    for (std::size_t i = 0; i <= degree0_; ++i) o.pod(links0(c)[i]);  // count, ids, zeros
  o.pod(std::uint64_t(upper_offset_.size()));
  for (std::uint32_t c = 0; c < n_; ++c)
    if (slot_[c] != kNone) {
      const std::size_t next = slot_[c] + 1 < upper_offset_.size() ? upper_offset_[slot_[c] + 1] : upper_links_.size();
      o.pod(c), o.pod(std::uint32_t((next - upper_offset_[slot_[c]]) / (1 + degree_)));  // node, its top layer
    }
  for (const std::uint32_t u : upper_links_) o.pod(u);
  return std::move(o.buf);
}

inline CompactGraph CompactGraph::load(const std::uint8_t* data, std::size_t size, DescriptorView rows, SearchParams& p,
                                       bool huge_pages, const std::string& what, std::size_t threads) {
  graph_bytes::In in(data, size, what);
  in.check(std::memcmp(in.take(8), graph_bytes::magic, 8) == 0, "wrong magic bytes");
  const auto version = in.pod<std::uint32_t>();
  require(version == graph_bytes::version, what, ": a stored graph of format ", version, "; this c2f reads ",
          graph_bytes::version, ": train again");
  CompactGraph g;
  const auto n = in.pod<std::uint64_t>(), dim = in.pod<std::uint64_t>();
  const auto degree0 = in.pod<std::uint64_t>(), degree = in.pod<std::uint64_t>();
  require(n == std::uint64_t(rows.rows()) && (n == 0 || dim == std::uint64_t(rows.cols())), what,
          ": the stored graph is of ", n, " rows of ", dim, " values, the database has ", rows.rows(), " of ",
          rows.cols(), ": train again");
  in.check(n == 0 || (dim >= 1 && dim <= 33025), dim, " values per row");
  in.check(n == 0 || (n < kNone && degree0 >= 1 && degree0 <= 4096 && degree >= 1 && degree <= degree0), "degrees ",
           degree0, " and ", degree);
  g.n_ = std::size_t(n), g.dim_ = std::size_t(dim), g.degree0_ = std::size_t(degree0), g.degree_ = std::size_t(degree);
  g.max_level_ = in.pod<std::int32_t>();
  g.entry_ = in.pod<std::uint32_t>();
  g.book_.lo = in.pod<float>(), g.book_.scale = in.pod<float>();
  in.check(g.max_level_ >= 0 && g.max_level_ <= 64 && (n == 0 || g.entry_ < n), "entry ", g.entry_, ", top layer ",
           g.max_level_);
  in.check(std::isfinite(g.book_.lo) && std::isfinite(g.book_.scale) && g.book_.scale > 0, "code book");
  p.ef = std::size_t(in.pod<std::uint64_t>()), p.rerank_extra = std::size_t(in.pod<std::uint64_t>());
  p.ef_upper = std::size_t(in.pod<std::uint64_t>()), p.max_distances = std::size_t(in.pod<std::uint64_t>());
  p.stop_ratio = in.pod<float>();
  in.check(p.ef >= 1 && p.ef <= (1u << 20) && p.ef_upper >= 1 && p.ef_upper <= (1u << 20) &&
               p.rerank_extra <= (1u << 20) && (p.stop_ratio == 0 || (p.stop_ratio >= 1 && p.stop_ratio < 1e30f)),
           "search parameters");
  if (n == 0) {
    in.check(in.pod<std::uint64_t>() == 0 && in.done(), "an empty graph with nodes");
    return g;
  }
  g.load_base_layer(in, huge_pages);
  g.load_upper_layers(in);
  in.check(in.done(), "trailing bytes");
  g.fill_rows_and_codes(rows, threads);
  return g;
}

inline void CompactGraph::load_base_layer(graph_bytes::In& in, bool huge_pages) {
  in.need(n_, 4);
  label_.resize(n_);
  in.u32s(label_.data(), n_);
  std::vector<bool> seen(n_, false);
  for (const std::uint32_t l : label_) {
    in.check(l < n_ && !seen[l], "row ", l, " out of range or twice");
    seen[l] = true;
  }
  in.need(n_, 4 * (1 + degree0_));
  allocate(huge_pages);
  for (std::uint32_t c = 0; c < n_; ++c) {
    std::uint32_t* l = links0(c);
    in.u32s(l, 1 + degree0_);
    in.check(l[0] <= degree0_, "node ", c, " has ", l[0], " links");
    for (std::uint32_t i = 1; i <= degree0_; ++i) in.check(i <= l[0] ? l[i] < n_ : l[i] == 0, "node ", c, "'s links");
  }
}

inline void CompactGraph::load_upper_layers(graph_bytes::In& in) {
  const auto m = in.pod<std::uint64_t>();
  in.check(m <= n_, m, " upper-layer nodes");
  in.need(m, 8);
  slot_.assign(n_, kNone);
  std::vector<std::uint32_t> top(static_cast<std::size_t>(m));
  std::uint64_t total = 0;
  for (std::uint32_t s = 0, last = 0; s < m; ++s) {
    const auto c = in.pod<std::uint32_t>();
    top[s] = in.pod<std::uint32_t>();
    in.check(c < n_ && (s == 0 || c > last), "upper-layer node ", c);
    last = c;
    in.check(top[s] >= 1 && top[s] <= std::uint32_t(max_level_), "node ", c, " on layers up to ", top[s]);
    slot_[c] = s;
    upper_offset_.push_back(std::size_t(total));
    total += top[s] * (1 + degree_);
  }
  in.check(max_level_ == 0 || (slot_[entry_] != kNone && top[slot_[entry_]] == std::uint32_t(max_level_)),
           "the entry is not on the top layer");
  in.need(total, 4);
  upper_links_.resize(std::size_t(total));
  in.u32s(upper_links_.data(), total);
  for (std::uint32_t s = 0; s < m; ++s)
    for (std::uint32_t lv = 1; lv <= top[s]; ++lv) {
      const std::uint32_t* l = upper_list(s, int(lv));
      in.check(l[0] <= degree_, "an upper list of ", l[0], " links");
      for (std::uint32_t i = 1; i <= l[0]; ++i)
        in.check(l[i] < n_ && slot_[l[i]] != kNone && top[slot_[l[i]]] >= lv, "a layer-", lv, " link to node ", l[i]);
    }
}

}  // namespace c2f::detail
