// Descriptor matching, the match-number check, geometric consistency grouping, non-maximum
// suppression and scene consistency.
#include <catch2/catch.hpp>
#include <random>
#include <set>

#include "c2f/c2f.hpp"
#include "test_helpers.hpp"

using namespace c2f;

TEST_CASE("match_descriptors pairs every query with its nearest row, filtered", "[recognition][matching]") {
  const DescriptorMatrix rows = test::random_rows(200, 32, 1);
  const DescriptorMatrix queries = test::random_rows(50, 32, 2);
  const BruteForceIndex index(make_view(rows));
  const std::vector<Correspondence> all = match_descriptors(make_view(queries), index);
  REQUIRE(all.size() == 50);
  for (const Correspondence& c : all) {
    const auto ref = test::naive_knn(rows, queries.row(Eigen::Index(c.query)).data(), 2);
    CHECK(c.model == ref[0].second);
    CHECK(c.sq_dist == Approx(ref[0].first).epsilon(1e-4));
  }
  MatchParams p;
  std::vector<float> d;
  for (const auto& c : all) d.push_back(c.sq_dist);
  std::sort(d.begin(), d.end());
  p.max_sq_dist = d[24];
  CHECK(match_descriptors(make_view(queries), index, p).size() == 25);
  MatchParams ratio;
  ratio.ratio = 0.9f;
  std::size_t expect = 0;
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    const auto ref = test::naive_knn(rows, queries.row(q).data(), 2);
    if (std::sqrt(ref[0].first) < 0.9 * std::sqrt(ref[1].first)) ++expect;
  }
  CHECK(match_descriptors(make_view(queries), index, ratio).size() == expect);
  CHECK(passes_match_number(all, p));
  CHECK_FALSE(passes_match_number(std::vector<Correspondence>(4), p));
  MatchParams bad;
  bad.ratio = 0.f;
  CHECK_THROWS_AS(match_descriptors(make_view(queries), index, bad), c2f::invalid_argument);
}

TEST_CASE("match_surfaces reports database rows of the given surfaces only", "[recognition][matching]") {
  FeatureDatabaseBuilder b;
  const auto o = b.add_object("a");
  const auto o2 = b.add_object("b");
  const DescriptorMatrix d0 = test::random_rows(30, 16, 3), d1 = test::random_rows(40, 16, 4),
                         d2 = test::random_rows(20, 16, 5);
  b.add_surface(o, Eigen::Matrix3Xf(Eigen::Matrix3Xf::Random(3, 30)), d0);
  b.add_surface(o, Eigen::Matrix3Xf(Eigen::Matrix3Xf::Random(3, 40)), d1);
  b.add_surface(o2, Eigen::Matrix3Xf(Eigen::Matrix3Xf::Random(3, 20)), d2);
  const auto db = b.build<BruteForceIndex>();
  const DescriptorMatrix q = d1.topRows(10);  // exact copies of surface 1's first rows
  const auto m = match_surfaces(db, make_view(q), {1, 2});
  REQUIRE(m.size() == 10);
  for (const auto& c : m) {
    CHECK(c.model == 30 + c.query);  // surface 1 starts at row 30
    CHECK(c.sq_dist == Approx(0.f).margin(1e-5));
  }
  for (const auto& c : match_surfaces(db, make_view(q), {2})) CHECK(db.surface_of(c.model) == 2);
  CHECK_THROWS_AS(match_surfaces(db, make_view(q), {7}), c2f::invalid_argument);
}

TEST_CASE("geometric consistency separates two instances of one object", "[recognition][grouping]") {
  std::mt19937 rng{11};
  std::uniform_real_distribution<float> u(-0.06f, 0.06f);
  const std::size_t n = 80;
  Eigen::Matrix3Xf model(3, Eigen::Index(n));
  for (Eigen::Index i = 0; i < model.size(); ++i) model.data()[i] = u(rng);
  const Eigen::Matrix4f Ta = make_pose(Eigen::Vector3f(0, 0, 1), 0.4f, Eigen::Vector3f(-0.15f, 0, 0.9f));
  const Eigen::Matrix4f Tb = make_pose(Eigen::Vector3f(1, 0, 1), 1.9f, Eigen::Vector3f(0.15f, 0.05f, 1.0f));
  const std::size_t outliers = 40;
  Eigen::Matrix3Xf scene(3, Eigen::Index(2 * n + outliers));
  scene.leftCols(Eigen::Index(n)) = transform_points(Ta, model);
  scene.middleCols(Eigen::Index(n), Eigen::Index(n)) = transform_points(Tb, model);
  std::uniform_real_distribution<float> w(-0.3f, 0.3f);
  std::vector<Correspondence> matches;
  std::vector<int> instance;  // 0 = a, 1 = b, -1 = outlier
  for (std::size_t i = 0; i < n; ++i) {
    matches.push_back({i, i, 0.1f + 0.001f * float(i)});
    instance.push_back(0);
    matches.push_back({n + i, i, 0.1f + 0.001f * float(i) + 0.0005f});
    instance.push_back(1);
  }
  for (std::size_t i = 0; i < outliers; ++i) {
    // drawn in sequence (the order in which a constructor's arguments are evaluated differs between compilers)
    const float z = w(rng), y = w(rng), x = w(rng);
    scene.col(Eigen::Index(2 * n + i)) = Eigen::Vector3f(x, y, 1.0f + z);
    matches.push_back({2 * n + i, std::size_t(rng() % n), 0.05f});  // outliers even look like good matches
    instance.push_back(-1);
  }
  GroupingParams p;
  p.consensus_distance = 0.005f;
  const auto groups = group_correspondences(matches, scene, model, p);
  REQUIRE(groups.size() >= 2);
  std::set<int> seen;
  for (std::size_t g = 0; g < 2; ++g) {
    std::size_t counts[2] = {0, 0}, outl = 0;
    for (std::size_t m : groups[g].members) {
      if (instance[m] < 0)
        ++outl;
      else
        ++counts[instance[m]];
    }
    const int which = counts[0] > counts[1] ? 0 : 1;
    CHECK(counts[which] >= n * 9 / 10);
    CHECK(counts[1 - which] == 0);
    CHECK(outl <= 2);
    seen.insert(which);
  }
  CHECK(seen.size() == 2);  // one group per instance
  for (std::size_t g = 2; g < groups.size(); ++g) CHECK(groups[g].members.size() < n / 4);
  GroupingParams bad;
  bad.min_group_size = 2;
  CHECK_THROWS_AS(group_correspondences(matches, scene, model, bad), c2f::invalid_argument);
  std::vector<Correspondence> out_of_range{{999, 0, 0.f}};
  CHECK_THROWS_WITH(group_correspondences(out_of_range, scene, model), Catch::Contains("out of range"));
}

namespace {
struct Hyp {
  std::size_t object = 0;
  Eigen::Matrix4f T_scene_model = Eigen::Matrix4f::Identity();
  double score = 0.0;
  int merged = 0;
};
}  // namespace

TEST_CASE("non-maximum suppression keeps the best of duplicates only", "[recognition][nms]") {
  const Eigen::Matrix4f T = make_pose(Eigen::Vector3f::UnitY(), 0.5f, Eigen::Vector3f(0, 0, 1));
  const Eigen::Matrix4f near = make_pose(Eigen::Vector3f::UnitZ(), 0.05f, Eigen::Vector3f(0.003f, 0, 0)) * T;
  const Eigen::Matrix4f far = make_pose(Eigen::Vector3f::UnitY(), 0.5f, Eigen::Vector3f(0.2f, 0, 1));
  std::vector<Hyp> h{{0, T, 0.5}, {0, near, 0.7}, {1, near, 0.4}, {0, far, 0.3}};
  const auto kept = non_maximum_suppression(h);
  REQUIRE(kept.size() == 3);
  CHECK(kept[0].score == 0.7);
  CHECK(kept[1].object == 1);
  CHECK(kept[2].score == 0.3);
}

TEST_CASE("scene consistency merges one label, drops the weaker of two labels, keeps separate instances",
          "[verification][consistency]") {
  const Eigen::AlignedBox3f box(Eigen::Vector3f::Constant(-0.05f), Eigen::Vector3f::Constant(0.05f));
  auto box_of = [&](std::size_t) { return box; };
  auto merge = [](const Hyp& a, const Hyp& b) {
    Hyp m = a;
    m.merged = a.merged + b.merged + 1;
    return m;
  };
  const Eigen::Matrix4f A = make_pose(Eigen::Vector3f::UnitZ(), 0.f, Eigen::Vector3f(0, 0, 1));
  const Eigen::Matrix4f A2 = make_pose(Eigen::Vector3f::UnitZ(), 0.3f, Eigen::Vector3f(0.02f, 0, 1));  // overlaps A
  const Eigen::Matrix4f B = make_pose(Eigen::Vector3f::UnitZ(), 0.f, Eigen::Vector3f(0.3f, 0, 1));     // apart
  CHECK(box_overlap(box, A, box, A2) > 0.5);
  CHECK(box_overlap(box, A, box, B) == 0.0);
  {
    std::vector<Hyp> h{{0, A, 0.8}, {0, A2, 0.6}, {0, B, 0.5}};
    const auto out = enforce_scene_consistency(h, box_of, merge);
    REQUIRE(out.size() == 2);  // A and A2 merged; B is a second instance
    CHECK(out[0].merged == 1);
    CHECK(out[1].merged == 0);
  }
  {
    std::vector<Hyp> h{{1, A2, 0.6}, {0, A, 0.8}};
    const auto out = enforce_scene_consistency(h, box_of, merge);
    REQUIRE(out.size() == 1);  // two labels in one place: the weaker goes
    CHECK(out[0].object == 0);
  }
  SceneConsistencyParams bad;
  bad.min_overlap = 0.0;
  CHECK_THROWS_AS(enforce_scene_consistency(std::vector<Hyp>{}, box_of, merge, bad), c2f::invalid_argument);
}
