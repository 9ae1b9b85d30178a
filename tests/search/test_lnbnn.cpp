// LNBNN (Algorithm 1) against a reference written here from the paper, NBNN against Eq. 5, the
// feature database's checks, and a user index type with members.
#include <catch2/catch.hpp>
#include <map>

#include "../examples/common/synthetic_features.hpp"
#include "c2f/c2f.hpp"
#include "test_helpers.hpp"

namespace {

/// A user's own index with the concept's member functions, defined only in this test.
class MemberScanIndex {
 public:
  explicit MemberScanIndex(c2f::DescriptorView v) : rows_(v) {}
  MemberScanIndex() = default;
  std::size_t size() const { return std::size_t(rows_.rows()); }
  std::size_t dim() const { return std::size_t(rows_.cols()); }
  std::size_t knn_search(const float* q, std::size_t k, std::size_t* idx, float* sq) const {
    const auto r = c2f::test::naive_knn(rows_, q, k);
    for (std::size_t i = 0; i < r.size(); ++i) {
      idx[i] = r[i].second;
      sq[i] = float(r[i].first);
    }
    return r.size();
  }

 private:
  c2f::DescriptorMatrix rows_;
};

struct Layout {
  std::vector<std::size_t> surface_of_row, object_of_surface;
};

/// Builds a database of `objects` x `surfaces` surfaces of `per` rows each, taken in order from `rows`.
template <class Index>
c2f::FeatureDatabase<Index> make_db(const c2f::DescriptorMatrix& rows, std::size_t objects, std::size_t surfaces,
                                    std::size_t per, Layout& layout) {
  c2f::FeatureDatabaseBuilder b;
  std::size_t r = 0;
  for (std::size_t o = 0; o < objects; ++o) {
    const std::size_t id = b.add_object("obj" + std::to_string(o));
    for (std::size_t s = 0; s < surfaces; ++s, r += per) {
      Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, Eigen::Index(per));
      c2f::DescriptorMatrix d = rows.middleRows(Eigen::Index(r), Eigen::Index(per));
      b.add_surface(id, pts, d);
      layout.object_of_surface.push_back(o);
      for (std::size_t i = 0; i < per; ++i) layout.surface_of_row.push_back(layout.object_of_surface.size() - 1);
    }
  }
  return b.template build<Index>();
}

/// Algorithm 1 written directly from the paper, on naive double-precision k-NN.
std::vector<std::pair<double, std::size_t>> reference_lnbnn(const c2f::DescriptorMatrix& rows, const Layout& layout,
                                                            const c2f::DescriptorMatrix& queries, std::size_t r,
                                                            std::size_t t) {
  std::map<std::size_t, double> totals;
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    const auto nn = c2f::test::naive_knn(rows, queries.row(q).data(), r + 1);
    const double dist0 = nn[r].first;
    std::map<std::size_t, double> nearest;  // surface -> its nearest occurrence among the first r
    for (std::size_t j = 0; j < r; ++j) {
      const std::size_t s = layout.surface_of_row[nn[j].second];
      if (!nearest.count(s)) nearest[s] = nn[j].first;
    }
    for (const auto& [s, dist] : nearest) totals[s] += dist - dist0;
  }
  std::vector<std::pair<double, std::size_t>> sorted;
  for (const auto& [s, score] : totals) sorted.emplace_back(score, s);
  std::sort(sorted.begin(), sorted.end());
  sorted.resize(std::min(t, sorted.size()));
  return sorted;
}

}  // namespace

TEMPLATE_TEST_CASE("LNBNN equals the reference Algorithm 1", "[search][lnbnn]", c2f::BruteForceIndex, c2f::KdTreeIndex,
                   MemberScanIndex) {
  const bool clustered = GENERATE(false, true);
  const std::size_t d = 64, objects = 6, surfaces = 5, per = 40;
  const std::size_t n = objects * surfaces * per;
  const auto rows = clustered ? c2f::test::clustered_rows(n, d, 12, 0.08f, 11) : c2f::test::random_rows(n, d, 11);
  const auto queries = clustered ? c2f::test::clustered_rows(80, d, 12, 0.08f, 12) : c2f::test::random_rows(80, d, 12);
  Layout layout;
  const auto db = make_db<TestType>(rows, objects, surfaces, per, layout);
  c2f::LnbnnParams p;
  p.r = GENERATE(1, 5, 10);
  p.t = 12;
  const auto got = c2f::lnbnn(db, queries, p);
  const auto ref = reference_lnbnn(rows, layout, queries, p.r, p.t);
  REQUIRE(got.candidates.size() == ref.size());
  CHECK(got.num_queries == 80);
  CHECK(got.num_scored == 80);
  for (std::size_t i = 0; i < ref.size(); ++i) {
    CHECK(got.candidates[i].surface == ref[i].second);
    CHECK(got.candidates[i].score == Approx(ref[i].first).epsilon(1e-4));
    CHECK(got.candidates[i].score <= 0.0);
    CHECK(got.candidates[i].object == layout.object_of_surface[ref[i].second]);
  }
}

TEST_CASE("LNBNN ranks the true object first on noisy copies of its training set", "[search][lnbnn]") {
  c2f::examples::SyntheticFeatureParams sp;
  sp.num_objects = 12;
  sp.dim = 128;
  sp.prototypes_per_object = 150;
  const c2f::examples::SyntheticFeatureWorld world(sp);
  c2f::FeatureDatabaseBuilder b;
  c2f::examples::add_to_builder(world, b);
  const auto db = b.build<c2f::BruteForceIndex>();
  REQUIRE(db.num_objects() == 12);
  REQUIRE(db.num_surfaces() == 12 * 37);
  REQUIRE(db.has_normals());
  const c2f::Nbnn nbnn(db, [](c2f::DescriptorView v) { return c2f::BruteForceIndex(v); });
  std::size_t lnbnn_right = 0, nbnn_right = 0, trials = 0;
  for (std::size_t o = 0; o < 12; ++o) {
    for (int view = 0; view < 2; ++view, ++trials) {
      const auto q =
          world.query(o, 0.3 + 2.1 * view + 0.5 * double(o), 150, 0.12f, 0.2f, 100 + o * 2 + std::size_t(view));
      const auto cand = c2f::vote(c2f::lnbnn(db, q));
      REQUIRE_FALSE(cand.empty());
      lnbnn_right += cand.front().object == o;
      nbnn_right += nbnn.classify(q).front().object == o;
    }
  }
  CHECK(lnbnn_right == trials);
  CHECK(nbnn_right == trials);
}

TEST_CASE("NBNN agrees with Eq. 5", "[search][nbnn]") {
  const std::size_t d = 32, objects = 4, surfaces = 3, per = 30;
  const auto rows = c2f::test::clustered_rows(objects * surfaces * per, d, 8, 0.1f, 5);
  const auto queries = c2f::test::clustered_rows(25, d, 8, 0.1f, 6);
  Layout layout;
  const auto db = make_db<c2f::BruteForceIndex>(rows, objects, surfaces, per, layout);
  const c2f::Nbnn nbnn(db, [](c2f::DescriptorView v) { return c2f::KdTreeIndex(v); });
  const auto got = nbnn.classify(queries);
  REQUIRE(got.size() == objects);
  std::vector<double> expect(objects, 0.0);
  for (std::size_t o = 0; o < objects; ++o) {
    const c2f::DescriptorMatrix obj_rows =
        rows.middleRows(Eigen::Index(o * surfaces * per), Eigen::Index(surfaces * per));
    for (Eigen::Index q = 0; q < queries.rows(); ++q)
      expect[o] += c2f::test::naive_knn(obj_rows, queries.row(q).data(), 1)[0].first;
  }
  for (std::size_t i = 0; i < objects; ++i) {
    CHECK(got[i].sum_sq_dist == Approx(expect[got[i].object]).epsilon(1e-4));
    if (i > 0) CHECK(got[i].sum_sq_dist >= got[i - 1].sum_sq_dist);
  }
  const auto best = std::min_element(expect.begin(), expect.end()) - expect.begin();
  CHECK(got.front().object == std::size_t(best));
}

TEST_CASE("LNBNN is the same with 1 and 2 threads", "[search][lnbnn][determinism]") {
  const auto rows = c2f::test::clustered_rows(4 * 5 * 50, 96, 10, 0.05f, 21);
  const auto queries = c2f::test::clustered_rows(200, 96, 10, 0.05f, 22);
  Layout layout;
  const auto db = make_db<c2f::BruteForceIndex>(rows, 4, 5, 50, layout);
  c2f::LnbnnParams p1, p2;
  p1.num_threads = 1;
  p2.num_threads = 2;
  const auto a = c2f::lnbnn(db, queries, p1), b = c2f::lnbnn(db, queries, p2);
  REQUIRE(a.candidates.size() == b.candidates.size());
  for (std::size_t i = 0; i < a.candidates.size(); ++i) {
    CHECK(a.candidates[i].surface == b.candidates[i].surface);
    CHECK(a.candidates[i].score == b.candidates[i].score);
  }
}

TEST_CASE("the feature database and LNBNN refuse bad input", "[search][errors]") {
  c2f::FeatureDatabaseBuilder b;
  CHECK_THROWS_AS(b.build<c2f::BruteForceIndex>(), c2f::invalid_argument);
  CHECK_THROWS_WITH(b.add_object(""), Catch::Contains("name is empty"));
  const std::size_t o = b.add_object("box");
  CHECK_THROWS_WITH(b.add_object("box"), Catch::Contains("already"));
  Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 10);
  c2f::DescriptorMatrix desc = c2f::test::random_rows(10, 16, 1);
  CHECK_THROWS_WITH(b.add_surface(7, pts, desc), Catch::Contains("unknown object"));
  CHECK_THROWS_WITH(b.add_surface(o, Eigen::Matrix3Xf(3, 0), c2f::DescriptorMatrix(0, 16)),
                    Catch::Contains("no keypoints"));
  CHECK_THROWS_WITH(b.add_surface(o, pts, c2f::test::random_rows(9, 16, 1)),
                    Catch::Contains("10 points") && Catch::Contains("9 rows"));
  c2f::DescriptorMatrix bad = desc;
  bad(4, 2) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(b.add_surface(o, pts, bad), Catch::Contains("descriptor 4"));
  Eigen::Matrix3Xf bad_pts = pts;
  bad_pts(1, 3) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_WITH(b.add_surface(o, bad_pts, desc), Catch::Contains("keypoint 3"));
  c2f::PointNormalCloud zero_normals{pts, Eigen::Matrix3Xf::Zero(3, 10)};
  CHECK_THROWS_WITH(b.add_surface(o, zero_normals, desc), Catch::Contains("normal 0 is zero"));
  b.add_surface(o, pts, desc);
  CHECK_THROWS_WITH(b.add_surface(o, pts, c2f::test::random_rows(10, 17, 1)), Catch::Contains("dimension 17"));
  c2f::PointNormalCloud with_normals{pts, Eigen::Matrix3Xf::Ones(3, 10)};
  CHECK_THROWS_WITH(b.add_surface(o, with_normals, desc), Catch::Contains("normals, or none"));
  const auto db = b.build<c2f::BruteForceIndex>();
  CHECK(db.size() == 10);

  c2f::LnbnnParams p;
  CHECK_THROWS_WITH(c2f::lnbnn(db, c2f::test::random_rows(3, 15, 2), p), Catch::Contains("dimension 15"));
  c2f::DescriptorMatrix q = c2f::test::random_rows(3, 16, 2);
  q(2, 0) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(c2f::lnbnn(db, q, p), Catch::Contains("descriptor 2"));
  p.r = 0;
  CHECK_THROWS_WITH(c2f::lnbnn(db, desc, p), Catch::Contains("r must be"));
  p.r = 3;
  p.t = 0;
  CHECK_THROWS_WITH(c2f::lnbnn(db, desc, p), Catch::Contains("t must be"));
  const c2f::FeatureDatabase<c2f::BruteForceIndex> empty;
  CHECK_THROWS_WITH(c2f::lnbnn(empty, desc), Catch::Contains("empty"));
  c2f::VotingParams vp;
  vp.min_vote_share = 1.5;
  CHECK_THROWS_AS(c2f::vote(c2f::LnbnnResult{}, vp), c2f::invalid_argument);
}

TEST_CASE("LNBNN on a database smaller than r+1 uses the last neighbour as dist_0", "[search][lnbnn]") {
  c2f::FeatureDatabaseBuilder b;
  const auto o = b.add_object("tiny");
  Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 3);
  b.add_surface(o, pts, c2f::test::random_rows(3, 8, 1));
  const auto db = b.build<c2f::BruteForceIndex>();
  const auto res = c2f::lnbnn(db, c2f::test::random_rows(4, 8, 2));
  CHECK(res.num_scored == 4);
  REQUIRE(res.candidates.size() == 1);
  CHECK(res.candidates[0].score < 0.0);
}
