// Umeyama, RANSAC and ICP against synthetic ground-truth poses across noise and outlier levels.
#include <atomic>
#include <catch2/catch.hpp>
#include <limits>
#include <random>

#include "../examples/common/synthetic_scene.hpp"
#include "c2f/c2f.hpp"
#include "test_helpers.hpp"

using namespace c2f;

namespace {

Eigen::Matrix3Xf random_points(std::size_t n, float extent, std::uint64_t seed) {
  std::mt19937 rng{std::uint32_t(seed)};
  std::uniform_real_distribution<float> u(-extent, extent);
  Eigen::Matrix3Xf p(3, Eigen::Index(n));
  for (Eigen::Index i = 0; i < p.size(); ++i) p.data()[i] = u(rng);
  return p;
}

Eigen::Matrix4f some_pose(std::uint64_t seed) {
  std::mt19937 rng{std::uint32_t(seed)};
  std::normal_distribution<float> g(0.f, 1.f);
  return make_pose(Eigen::Vector3f(g(rng), g(rng), g(rng)), 0.3f + 2.5f * std::abs(g(rng)) / 3.f,
                   Eigen::Vector3f(0.2f * g(rng), 0.2f * g(rng), 0.8f + 0.1f * g(rng)));
}

Eigen::Matrix3Xf add_noise(Eigen::Matrix3Xf p, float sigma, std::uint64_t seed) {
  std::mt19937 rng{std::uint32_t(seed)};
  std::normal_distribution<float> g(0.f, sigma);
  for (Eigen::Index i = 0; i < p.size(); ++i) p.data()[i] += g(rng);
  return p;
}

double deg(double rad) { return rad * 180.0 / M_PI; }

}  // namespace

TEST_CASE("umeyama is exact on noise-free pairs and returns a rotation", "[registration][umeyama]") {
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const Eigen::Matrix3Xf src = random_points(50, 0.1f, seed);
    const Eigen::Matrix4f T = some_pose(seed + 10);
    const UmeyamaResult r = umeyama(src, transform_points(T, src));
    REQUIRE(r.valid);
    const PoseError e = pose_error(r.T_target_source, T);
    CHECK(e.translation < 1e-5);
    CHECK(e.rotation < 1e-5);
    CHECK(r.rmse < 1e-5);
    CHECK(r.T_target_source.topLeftCorner<3, 3>().determinant() == Approx(1.0).margin(1e-5));
  }
}

TEST_CASE("umeyama stays within tolerance under noise and ignores zero-weight pairs", "[registration][umeyama]") {
  const Eigen::Matrix3Xf src = random_points(300, 0.1f, 3);
  const Eigen::Matrix4f T = some_pose(4);
  Eigen::Matrix3Xf dst = add_noise(transform_points(T, src), 0.001f, 5);
  const UmeyamaResult noisy = umeyama(src, dst);
  REQUIRE(noisy.valid);
  CHECK(pose_error(noisy.T_target_source, T).translation < 0.001);
  CHECK(deg(pose_error(noisy.T_target_source, T).rotation) < 0.5);
  CHECK(noisy.rmse == Approx(0.001 * std::sqrt(3.0)).epsilon(0.15));

  Eigen::Matrix3Xf clean = transform_points(T, src);
  Eigen::VectorXf w = Eigen::VectorXf::Ones(src.cols());
  for (Eigen::Index i = 0; i < 100; ++i) {  // a third of the pairs are gross outliers with weight 0
    clean.col(i) += Eigen::Vector3f(0.5f, -0.3f, 0.2f);
    w(i) = 0.f;
  }
  const UmeyamaResult weighted = umeyama(src, clean, w);
  REQUIRE(weighted.valid);
  CHECK(pose_error(weighted.T_target_source, T).translation < 1e-5);
}

TEST_CASE("umeyama never returns a reflection", "[registration][umeyama]") {
  // the target is a mirror image of the source: the best proper rotation, not the mirror
  const Eigen::Matrix3Xf src = random_points(40, 0.1f, 8);
  Eigen::Matrix3Xf mirrored = src;
  mirrored.row(0) *= -1.f;
  const UmeyamaResult r = umeyama(src, mirrored);
  REQUIRE(r.valid);
  CHECK(r.T_target_source.topLeftCorner<3, 3>().determinant() == Approx(1.0).margin(1e-5));
  CHECK(r.rmse > 0.01);
}

TEST_CASE("umeyama flags degenerate pairs and rejects bad input", "[registration][umeyama][errors]") {
  Eigen::Matrix3Xf line(3, 10);
  for (int i = 0; i < 10; ++i) line.col(i) = Eigen::Vector3f(0.01f * float(i), 0.02f * float(i), 0.f);
  CHECK_FALSE(umeyama(line, line).valid);
  const Eigen::Matrix3Xf same = Eigen::Matrix3Xf::Constant(3, 5, 0.3f);
  const UmeyamaResult dup = umeyama(same, same);
  CHECK_FALSE(dup.valid);
  CHECK(dup.T_target_source.allFinite());
  CHECK_THROWS_AS(umeyama(random_points(2, 1, 1), random_points(2, 1, 2)), c2f::invalid_argument);
  CHECK_THROWS_AS(umeyama(random_points(5, 1, 1), random_points(4, 1, 2)), c2f::invalid_argument);
  Eigen::Matrix3Xf nan = random_points(5, 1, 1);
  nan(1, 2) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(umeyama(nan, random_points(5, 1, 2)), Catch::Contains("NaN"));
  CHECK_THROWS_AS(umeyama(random_points(5, 1, 1), random_points(5, 1, 2), Eigen::VectorXf::Constant(5, -1.f)),
                  c2f::invalid_argument);
}

namespace {
struct OutlierSet {
  Eigen::Matrix3Xf src, dst;
  std::vector<char> inlier;
};
OutlierSet with_outliers(std::size_t n, double outlier_share, const Eigen::Matrix4f& T, std::uint64_t seed) {
  OutlierSet s;
  s.src = random_points(n, 0.08f, seed);
  s.dst = add_noise(transform_points(T, s.src), 0.001f, seed + 1);
  s.inlier.assign(n, 1);
  std::mt19937 rng{std::uint32_t(seed + 2)};
  std::uniform_real_distribution<float> u(-0.15f, 0.15f);
  const std::size_t outliers = std::size_t(double(n) * outlier_share);
  for (std::size_t i = 0; i < outliers; ++i) {  // outliers: scene points anywhere near the object
    s.dst.col(Eigen::Index(i)) = T.topRightCorner<3, 1>() + Eigen::Vector3f(u(rng), u(rng), u(rng));
    s.inlier[i] = 0;
  }
  return s;
}
}  // namespace

TEST_CASE("ransac recovers the pose with 50%, 80% and 90% outliers", "[registration][ransac]") {
  const double share = GENERATE(0.5, 0.8, 0.9);
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const Eigen::Matrix4f T = some_pose(seed * 7);
    const OutlierSet s = with_outliers(200, share, T, seed * 13);
    RansacParams p;
    p.inlier_threshold = 0.005f;
    p.seed = seed;
    const RansacResult r = ransac(s.src, s.dst, p);
    INFO("outliers " << share << " seed " << seed);
    REQUIRE(r.converged);
    const PoseError e = pose_error(r.T_target_source, T);
    CHECK(e.translation < 0.002);
    CHECK(deg(e.rotation) < 1.0);
    std::size_t true_inliers = 0, wrong = 0;
    for (char c : s.inlier) true_inliers += std::size_t(c);
    for (std::size_t i : r.inliers) wrong += s.inlier[i] ? 0 : 1;
    CHECK(r.num_inliers >= true_inliers * 9 / 10);
    CHECK(wrong <= r.num_inliers / 20 + 1);  // a chance outlier may land within 5 mm
    CHECK(r.iterations <= p.max_iterations);
  }
}

TEST_CASE("ransac gives the same pose for the same seed whatever the thread count",
          "[registration][ransac][determinism]") {
  const Eigen::Matrix4f T = some_pose(3);
  const OutlierSet s = with_outliers(300, 0.8, T, 5);
  RansacParams p;
  p.inlier_threshold = 0.005f;
  p.num_threads = 1;
  const RansacResult a = ransac(s.src, s.dst, p);
  p.num_threads = 2;
  const RansacResult b = ransac(s.src, s.dst, p);
  REQUIRE(a.converged);
  CHECK(a.T_target_source == b.T_target_source);  // bit-identical
  CHECK(a.iterations == b.iterations);
  CHECK(a.inliers == b.inliers);
  p.seed = 777;  // another seed: another sample sequence, still the right pose
  const RansacResult c = ransac(s.src, s.dst, p);
  REQUIRE(c.converged);
  CHECK(pose_error(c.T_target_source, T).translation < 0.002);
}

TEST_CASE("ransac stops early once confident", "[registration][ransac]") {
  const Eigen::Matrix4f T = some_pose(9);
  const OutlierSet s = with_outliers(200, 0.2, T, 9);
  RansacParams p;
  p.inlier_threshold = 0.005f;
  const RansacResult r = ransac(s.src, s.dst, p);
  REQUIRE(r.converged);
  CHECK(r.iterations < 1000);  // 80% inliers need ~10 samples at 0.999; one block is drawn
}

TEST_CASE("ransac flags too few and degenerate correspondences", "[registration][ransac][errors]") {
  CHECK_FALSE(ransac(random_points(2, 1, 1), random_points(2, 1, 2)).converged);
  CHECK_FALSE(ransac(Eigen::Matrix3Xf(3, 0), Eigen::Matrix3Xf(3, 0)).converged);
  Eigen::Matrix3Xf line(3, 20);
  for (int i = 0; i < 20; ++i) line.col(i) = Eigen::Vector3f(0.01f * float(i), 0.f, 0.f);
  const RansacResult r = ransac(line, line);
  CHECK_FALSE(r.converged);
  CHECK(r.T_target_source.allFinite());
  const Eigen::Matrix3Xf same = Eigen::Matrix3Xf::Constant(3, 8, 0.1f);
  CHECK_FALSE(ransac(same, same).converged);
  CHECK_THROWS_AS(ransac(random_points(5, 1, 1), random_points(6, 1, 1)), c2f::invalid_argument);
  RansacParams bad;
  bad.confidence = 1.0;
  CHECK_THROWS_WITH(ransac(random_points(5, 1, 1), random_points(5, 1, 1), bad), Catch::Contains("confidence"));
}

namespace {
// A box model and a partial, noisy, independently sampled view of it posed by T.
struct IcpCase {
  PointNormalCloud model;
  Eigen::Matrix3Xf view;
  Eigen::Matrix4f T_scene_model;
};
IcpCase icp_case(std::uint64_t seed) {
  examples::SyntheticSceneParams sp;
  sp.num_objects = 1;
  sp.seed = seed;
  sp.clutter = 0.0;
  sp.occlusion = 0.3;
  const examples::SyntheticSceneWorld world(sp);
  const examples::SyntheticScene sc = world.scene({0}, seed);
  return {world.models()[0].dense, sc.segments[0].points, sc.T_scene_model[0]};
}
}  // namespace

TEST_CASE("icp converges from 10 degrees and 2 cm off, both metrics", "[registration][icp]") {
  const IcpMethod method = GENERATE(IcpMethod::point_to_plane, IcpMethod::point_to_point);
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const IcpCase c = icp_case(seed);
    const IndexedCloud<> target(c.model);
    const Eigen::Matrix4f T_model_scene = inverse_pose(c.T_scene_model);
    // start 10 degrees and 2 cm away from the truth
    const Eigen::Matrix4f off = make_pose(Eigen::Vector3f(1, 2, 0.5f), float(10 * M_PI / 180),
                                          Eigen::Vector3f(0.02f, 0, 0).normalized() * 0.02f);
    IcpParams p;
    p.method = method;
    p.max_correspondence_distance = 0.05f;
    p.max_iterations = 100;
    const IcpResult r = icp(c.view, target, off * T_model_scene, p);
    INFO("seed " << seed << " method " << (method == IcpMethod::point_to_plane ? "point_to_plane" : "point_to_point")
                 << " iterations " << r.iterations << " rmse " << r.rmse);
    CHECK(r.converged);
    // compared as T_scene_model: the object's position, not the camera's seen from the object
    const PoseError e = pose_error(inverse_pose(r.T_target_source), c.T_scene_model);
    CHECK(e.translation < 0.001);
    // point-to-point settles in a slightly biased minimum when scene and model are sampled differently
    CHECK(deg(e.rotation) < (method == IcpMethod::point_to_plane ? 0.5 : 1.5));
    CHECK(r.rmse < 0.003);
    CHECK(r.inlier_ratio > 0.95);
    CHECK(r.iterations > 1);
  }
}

TEST_CASE("icp on an even subsample of the source pairs at most max_source_points and still converges",
          "[registration][icp]") {
  const IcpCase c = icp_case(1);
  const IndexedCloud<> target(c.model);
  const Eigen::Matrix4f off =
      make_pose(Eigen::Vector3f(1, 2, 0.5f), float(5 * M_PI / 180), Eigen::Vector3f(0.01f, 0, 0));
  const Eigen::Matrix4f init = off * inverse_pose(c.T_scene_model);
  IcpParams p;
  p.max_correspondence_distance = 0.03f;
  p.max_iterations = 100;
  const IcpResult all = icp(c.view, target, init, p);
  REQUIRE(c.view.cols() > 400);
  p.max_source_points = 200;
  const IcpResult sub = icp(c.view, target, init, p);
  INFO("source points " << c.view.cols() << ", paired of the subsample " << sub.num_inliers);
  CHECK(sub.converged);
  CHECK(sub.num_inliers <= 200);
  CHECK(sub.num_inliers > 150);
  const PoseError e = pose_error(inverse_pose(sub.T_target_source), c.T_scene_model);
  CHECK(e.translation < 0.002);
  CHECK(deg(e.rotation) < 1.0);
  CHECK(all.num_inliers > sub.num_inliers);
  p.max_source_points = std::size_t(c.view.cols());  // as many as there are: every point, the same result
  CHECK(icp(c.view, target, init, p).T_target_source == all.T_target_source);
}

namespace {
/// A KD tree that counts its bounded searches (ICP's pairing) and those given a bound below `wide_sq`; with
/// wide_sq > 0 it always searches within wide_sq and applies the bound it was given after: the pairs of an icp that
/// never tightens its bounds.
struct ProbedKdTree {
  static inline std::atomic<std::size_t> searches{0}, tighter{0};
  static inline float wide_sq = 0.0f;  // 0: search within the bound given
  KdTreeIndex tree;
  ProbedKdTree() = default;
  explicit ProbedKdTree(DescriptorView rows) : tree(rows) {}
  std::size_t size() const { return tree.size(); }
  std::size_t dim() const { return tree.dim(); }
  std::size_t knn_search(const float* q, std::size_t k, std::size_t* idx, float* sq) const {
    return tree.knn_search(q, k, idx, sq);
  }
  std::size_t nearest_within(const float* q, float max_sq, std::size_t* idx, float* sq) const {
    ++searches;
    tighter += max_sq < wide_sq;
    if (wide_sq <= 0.0f) return tree.nearest_within(q, max_sq, idx, sq);
    return tree.nearest_within(q, wide_sq, idx, sq) == 1 && *sq < max_sq ? 1 : 0;
  }
};
}  // namespace

TEST_CASE("icp's bounds tightened to the pairs of the step before find the same pairs: the same poses, bit for bit",
          "[registration][icp]") {
  const IcpMethod method = GENERATE(IcpMethod::point_to_plane, IcpMethod::point_to_point);
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const IcpCase c = icp_case(seed);
    const Eigen::Matrix4f init =
        make_pose(Eigen::Vector3f(1, 2, 0.5f), float(8 * M_PI / 180), Eigen::Vector3f(0.015f, 0, 0)) *
        inverse_pose(c.T_scene_model);
    IcpParams p;
    p.method = method;
    p.max_correspondence_distance = 0.03f;
    p.max_iterations = 100;
    ProbedKdTree::wide_sq = p.max_correspondence_distance * p.max_correspondence_distance;
    ProbedKdTree::tighter = 0;
    const IcpResult tight = icp(c.view, IndexedCloud<KdTreeIndex>(c.model), init, p);
    const IcpResult wide = icp(c.view, IndexedCloud<ProbedKdTree>(c.model), init, p);
    INFO("seed " << seed << " iterations " << tight.iterations << ", searches with a tighter bound "
                 << ProbedKdTree::tighter);
    CHECK(ProbedKdTree::tighter > std::size_t(c.view.cols()));  // every step after the first
    CHECK(tight.T_target_source == wide.T_target_source);
    CHECK(tight.iterations == wide.iterations);
    CHECK(tight.rmse == wide.rmse);
    CHECK(tight.num_inliers == wide.num_inliers);
  }
}

TEST_CASE("icp converged first on coarse_source_points ends where the full icp ends, with fewer searches",
          "[registration][icp]") {
  const IcpMethod method = GENERATE(IcpMethod::point_to_plane, IcpMethod::point_to_point);
  const IcpCase c = icp_case(2);
  const IndexedCloud<ProbedKdTree> target(c.model);
  const Eigen::Matrix4f init =
      make_pose(Eigen::Vector3f(1, 2, 0.5f), float(8 * M_PI / 180), Eigen::Vector3f(0.015f, 0, 0)) *
      inverse_pose(c.T_scene_model);
  IcpParams p;
  p.method = method;
  p.max_correspondence_distance = 0.03f;
  p.max_iterations = 100;
  ProbedKdTree::wide_sq = 0.0f;  // searches within the bounds icp gives
  ProbedKdTree::searches = 0;
  const IcpResult full = icp(c.view, target, init, p);
  const std::size_t full_searches = ProbedKdTree::searches;
  REQUIRE(c.view.cols() > 1000);
  p.coarse_source_points = 150;
  ProbedKdTree::searches = 0;
  const IcpResult two = icp(c.view, target, init, p);
  const std::size_t two_searches = ProbedKdTree::searches;
  INFO("source points " << c.view.cols() << ", iterations " << full.iterations << " / " << two.iterations
                        << ", searches " << full_searches << " / " << two_searches);
  REQUIRE(full.converged);
  CHECK(two.converged);
  CHECK(two.num_inliers == full.num_inliers);  // counted over every point, as the full icp's
  // as close to the truth as the full icp (the accuracy "icp converges from 10 degrees..." asks of each metric)
  const PoseError truth = pose_error(inverse_pose(two.T_target_source), c.T_scene_model);
  CHECK(truth.translation < 0.001);
  CHECK(deg(truth.rotation) < (method == IcpMethod::point_to_plane ? 0.5 : 1.5));
  if (method == IcpMethod::point_to_plane) {  // point-to-point creeps to where it settles: its end is less sharp
    const PoseError e = pose_error(two.T_target_source, full.T_target_source);
    CHECK(e.translation < 2e-4);
    CHECK(deg(e.rotation) < 0.05);
  }
  CHECK(two_searches < full_searches);
  // at most max_iterations in all: the second phase still gets its 2
  p.max_iterations = 3;
  const IcpResult short_run = icp(c.view, target, init, p);
  CHECK(short_run.iterations <= 5);
  CHECK(short_run.iterations >= 2);
}

TEST_CASE("icp reports converged=false without overlap or within too few iterations", "[registration][icp]") {
  const IcpCase c = icp_case(2);
  const IndexedCloud<> target(c.model);
  const Eigen::Matrix4f T_model_scene = inverse_pose(c.T_scene_model);
  const Eigen::Matrix4f far = make_pose(Eigen::Vector3f::UnitZ(), 0.f, Eigen::Vector3f(0.5f, 0, 0)) * T_model_scene;
  const IcpResult none = icp(c.view, target, far);
  CHECK_FALSE(none.converged);
  CHECK(none.inlier_ratio < 0.3);
  CHECK(none.T_target_source.allFinite());
  IcpParams one;
  one.max_iterations = 1;
  one.max_correspondence_distance = 0.05f;
  const Eigen::Matrix4f off = make_pose(Eigen::Vector3f::UnitX(), 0.17f, Eigen::Vector3f(0.02f, 0, 0));
  CHECK_FALSE(icp(c.view, target, off * T_model_scene, one).converged);
}

TEST_CASE("icp gives bit-identical poses with 1 and 2 threads", "[registration][icp][determinism]") {
  const IcpCase c = icp_case(3);
  const IndexedCloud<> target(c.model);
  const Eigen::Matrix4f init =
      make_pose(Eigen::Vector3f(0, 1, 1), 0.1f, Eigen::Vector3f(0.01f, 0.005f, 0)) * inverse_pose(c.T_scene_model);
  IcpParams p;
  p.num_threads = 1;
  const IcpResult a = icp(c.view, target, init, p);
  p.num_threads = 2;
  const IcpResult b = icp(c.view, target, init, p);
  CHECK(a.T_target_source == b.T_target_source);
  CHECK(a.iterations == b.iterations);
}

TEST_CASE("icp and IndexedCloud reject bad input", "[registration][icp][errors]") {
  CHECK_THROWS_WITH(IndexedCloud<>(Eigen::Matrix3Xf(3, 0)), Catch::Contains("no points"));
  Eigen::Matrix3Xf pts = random_points(10, 0.1f, 1);
  Eigen::Matrix3Xf zero_normals = Eigen::Matrix3Xf::Zero(3, 10);
  CHECK_THROWS_WITH(IndexedCloud<>(pts, zero_normals), Catch::Contains("normal 0 is zero"));
  const IndexedCloud<> no_normals(pts);
  CHECK_THROWS_WITH(icp(pts, no_normals), Catch::Contains("point_to_plane needs target normals"));
  IcpParams p2p;
  p2p.method = IcpMethod::point_to_point;
  CHECK_THROWS_WITH(icp(Eigen::Matrix3Xf(3, 0), no_normals, Eigen::Matrix4f::Identity(), p2p),
                    Catch::Contains("source has no points"));
  Eigen::Matrix3Xf nan = pts;
  nan(0, 0) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(icp(nan, no_normals, Eigen::Matrix4f::Identity(), p2p), c2f::invalid_argument);
  CHECK_THROWS_AS(IndexedCloud<>(nan), c2f::invalid_argument);
}

namespace {

using test::cloud_of;

// A mug in its own frame: a cylinder of radius 4 cm from z = 0 to 10 cm about the z axis (outer wall and
// bottom), and a handle, the outer half of a torus (major radius 2.5 cm, minor 6 mm) centred on the wall at
// x = 4 cm, z = 5 cm, in the xz plane. Outward normals; about 3 mm between points.
PointNormalCloud mug_cloud(bool handle = true) {
  std::vector<Eigen::Vector3f> p, n;
  const float pi = 3.14159265f, r = 0.04f, h = 0.10f, step = 0.003f;
  const int around = int(2 * pi * r / step), up = int(h / step);
  for (int i = 0; i < around; ++i)
    for (int j = 0; j <= up; ++j) {
      const float a = 2 * pi * float(i) / float(around);
      p.emplace_back(r * std::cos(a), r * std::sin(a), h * float(j) / float(up));
      n.emplace_back(std::cos(a), std::sin(a), 0.f);
    }
  for (float x = -r; x <= r; x += step)
    for (float y = -r; y <= r; y += step)
      if (x * x + y * y < r * r) p.emplace_back(x, y, 0.f), n.emplace_back(0.f, 0.f, -1.f);
  if (handle) {
    const float R = 0.025f, t = 0.006f;
    for (int i = 0; i <= 40; ++i)
      for (int j = 0; j < 13; ++j) {
        const float phi = -pi / 2 + pi * float(i) / 40.f, psi = 2 * pi * float(j) / 13.f;
        const Eigen::Vector3f radial(std::cos(phi), 0.f, std::sin(phi));  // in the xz plane
        const Eigen::Vector3f normal = std::cos(psi) * radial + std::sin(psi) * Eigen::Vector3f::UnitY();
        p.push_back(Eigen::Vector3f(r, 0.f, 0.05f) + R * radial + t * normal);
        n.push_back(normal);
      }
  }
  return cloud_of(p, n);
}

// 40 model keypoints on the mug's body, one turn of a helix from z = 2 cm (pairs that pin its turn)
Eigen::Matrix3Xf body_keypoints() {
  Eigen::Matrix3Xf kp(3, 40);
  for (Eigen::Index i = 0; i < 40; ++i) {
    const float a = 2 * 3.14159265f * float(i) / 40.f;
    kp.col(i) = Eigen::Vector3f(0.04f * std::cos(a), 0.04f * std::sin(a), 0.02f + 0.0015f * float(i));
  }
  return kp;
}

PointNormalCloud transformed(const PointNormalCloud& c, const Eigen::Matrix4f& T) {
  return {transform_points(T, c.points), transform_normals(T, c.normals)};
}

// What a 640 x 480 camera (fx = fy = 525) at the origin sees of a posed cloud in front of a wall: its depth
// image, each camera-facing point splatted over 5 x 5 pixels nearest first (a z-buffer), the wall 20 cm behind
// the cloud's origin elsewhere, and the cloud's points it sees (within 5 mm of the depth at their pixel).
struct CameraView {
  DepthImage depth;
  PointNormalCloud seen;
};
CameraView look_at(const PointNormalCloud& model, const Eigen::Matrix4f& T) {
  const PointNormalCloud s = transformed(model, T);
  CameraView v;
  v.depth.width = 640, v.depth.height = 480, v.depth.fx = v.depth.fy = 525.f, v.depth.cx = 320.f, v.depth.cy = 240.f;
  v.depth.depth.assign(640 * 480, std::numeric_limits<float>::quiet_NaN());
  auto pixel = [&](Eigen::Index i) {
    const Eigen::Vector3f p = s.points.col(i);
    return Eigen::Vector2i(int(std::lround(525.f * p.x() / p.z() + 320.f)),
                           int(std::lround(525.f * p.y() / p.z() + 240.f)));
  };
  auto facing = [&](Eigen::Index i) { return s.normals.col(i).dot(-s.points.col(i)) > 0.2f * s.points.col(i).norm(); };
  for (Eigen::Index i = 0; i < s.points.cols(); ++i) {
    if (!facing(i)) continue;
    const Eigen::Vector2i px = pixel(i);
    REQUIRE((px.x() >= 2 && px.y() >= 2 && px.x() < 638 && px.y() < 478));
    for (int dv = -2; dv <= 2; ++dv)
      for (int du = -2; du <= 2; ++du) {
        float& z = v.depth.depth[std::size_t((px.y() + dv) * 640 + px.x() + du)];
        if (!(z <= s.points(2, i))) z = s.points(2, i);
      }
  }
  std::vector<Eigen::Vector3f> p, n;
  for (Eigen::Index i = 0; i < s.points.cols(); ++i)
    if (facing(i) && s.points(2, i) < v.depth.at(pixel(i).x(), pixel(i).y()) + 0.005f)
      p.push_back(s.points.col(i)), n.push_back(s.normals.col(i));
  for (float& z : v.depth.depth)  // a wall 20 cm behind the object
    if (!std::isfinite(z)) z = T(2, 3) + 0.2f;
  v.seen = cloud_of(p, n);
  return v;
}

}  // namespace

TEST_CASE("find_revolution_axis finds a mug's axis wherever its handle puts the centroid, and no axis on a box",
          "[registration][revolution]") {
  const Eigen::Matrix4f T = make_pose(Eigen::Vector3f(1.f, 2.f, 0.5f), 0.7f, Eigen::Vector3f(0.03f, -0.02f, 0.01f));
  const IndexedCloud<KdTreeIndex> mug(transformed(mug_cloud(), T));
  const RevolutionAxis a = find_revolution_axis(mug);
  const Eigen::Vector3f true_dir = T.topLeftCorner<3, 3>() * Eigen::Vector3f::UnitZ();
  const Eigen::Vector3f true_point = T.topRightCorner<3, 1>();
  REQUIRE(a.found);
  CHECK(std::abs(a.direction.dot(true_dir)) > std::cos(1.0f * 3.14159265f / 180.f));
  const Eigen::Vector3f off = a.point - true_point;
  CHECK((off - true_dir * true_dir.dot(off)).norm() < 0.001f);  // on the true axis within 1 mm
  CHECK(a.min_overlap > 0.8);
  CHECK(a.min_overlap < 0.99);  // the handle breaks the symmetry: not an exact surface of revolution
  // a turn about the axis found (1 rad, between the tested turns) maps the body onto the model
  const Eigen::Matrix3Xf body = transform_points(a.turn(1.0f), transformed(mug_cloud(false), T).points);
  std::size_t on = 0;
  for (Eigen::Index i = 0; i < body.cols(); ++i) {
    std::size_t idx = 0;
    float sq = 0.f;
    on += traits::nearest_within(mug.index(), body.col(i).data(), 0.004f * 0.004f, &idx, &sq);
  }
  CHECK(double(on) > 0.99 * double(body.cols()));

  const RevolutionAxis cylinder = find_revolution_axis(IndexedCloud<KdTreeIndex>(transformed(mug_cloud(false), T)));
  REQUIRE(cylinder.found);
  CHECK(cylinder.min_overlap > 0.99);

  // a 10 x 6 x 4 cm box's faces: no turn but the half turns keeps it on itself
  std::vector<Eigen::Vector3f> p, n;
  const Eigen::Vector3f half(0.05f, 0.03f, 0.02f);
  for (int axis = 0; axis < 3; ++axis)
    for (float sgn : {-1.f, 1.f})
      for (float u = -1.f; u <= 1.f; u += 0.05f)
        for (float v = -1.f; v <= 1.f; v += 0.05f) {
          Eigen::Vector3f q;
          q(axis) = sgn;
          q((axis + 1) % 3) = u;
          q((axis + 2) % 3) = v;
          p.push_back(q.cwiseProduct(half));
          Eigen::Vector3f nn = Eigen::Vector3f::Zero();
          nn(axis) = sgn;
          n.push_back(nn);
        }
  const PointNormalCloud box = cloud_of(p, n);
  const RevolutionAxis b = find_revolution_axis(IndexedCloud<KdTreeIndex>(transformed(box, T)));
  CHECK_FALSE(b.found);
  CHECK(b.min_overlap < 0.8);

  RevolutionParams bad;
  bad.turns = 1;
  CHECK_THROWS_AS(find_revolution_axis(mug, bad), c2f::invalid_argument);
  CHECK_THROWS_AS(find_revolution_axis(IndexedCloud<KdTreeIndex>(mug.points())), c2f::invalid_argument);
}

TEST_CASE(
    "resolve_turn turns a mug back to its handle, and where the handle is hidden to the turn the "
    "correspondences agree with",
    "[registration][revolution]") {
  const PointNormalCloud model = mug_cloud();
  const IndexedCloud<KdTreeIndex> model_cloud(model);
  const RevolutionAxis axis = find_revolution_axis(model_cloud);
  REQUIRE(axis.found);
  const float pi = 3.14159265f, deg = 180.f / pi;
  auto handle_away = [](const Eigen::Matrix4f& T) {  // the handle's direction points away from the camera
    return (T.topLeftCorner<3, 3>() * Eigen::Vector3f::UnitX()).z() > 0.5f;
  };

  SECTION("the handle in view: the turn that explains its points wins, with or without the depth image") {
    // 60 cm in front of the camera, seen from above at 45 degrees, the handle to the right
    const Eigen::Matrix4f T_true = make_pose(Eigen::Vector3f::UnitX(), -2.3f, Eigen::Vector3f(0.f, 0.f, 0.6f)) *
                                   make_pose(Eigen::Vector3f::UnitZ(), 0.3f, Eigen::Vector3f::Zero());
    const CameraView view = look_at(model, T_true);
    const IndexedCloud<KdTreeIndex> segment(view.seen);
    TurnEvidence with_depth;
    with_depth.depth = &view.depth;
    // each turn's fit without the verifier's histograms is the verifier's fit, with and without the depth image
    const RevolutionParams rp;
    const VerificationParams vp;
    for (const TurnEvidence& ev : {TurnEvidence{}, with_depth}) {
      double best = -2.0, worst = 2.0;
      for (std::size_t k = 0; k < rp.turns; ++k) {
        const Eigen::Matrix4f T = detail::turned_pose(T_true, axis, k, rp.turns);
        const double fit = detail::turn_fit(model_cloud, segment, T, vp, rp, ev).fit;
        INFO("turn " << k << (ev.depth ? " with depth" : " without depth"));
        CHECK(detail::turn_score(model_cloud, segment, T, vp, rp, ev) == fit);
        best = std::max(best, fit), worst = std::min(worst, fit);
      }
      CHECK(best - worst > 0.05);  // the handle makes the turns differ: the fits compared are not all one number
    }
    const Eigen::Matrix4f away = make_pose(Eigen::Vector3f::UnitX(), 0.f, Eigen::Vector3f(0.f, 0.f, -1.f)) * T_true;
    CHECK(detail::turn_score(model_cloud, segment, away, vp, rp, TurnEvidence{}) ==
          detail::turn_fit(model_cloud, segment, away, vp, rp, TurnEvidence{}).fit);  // nothing explained: both 0
    for (const TurnEvidence& ev : {TurnEvidence{}, with_depth}) {
      const TurnResult r = resolve_turn(model_cloud, axis, view.seen.points, segment,
                                        Eigen::Matrix4f(T_true * axis.turn(pi / 2)), {}, {}, {}, ev);
      REQUIRE(r.changed);
      CHECK(r.turn == 18);  // three quarters on: back to the truth
      const PoseError e = pose_error(r.T_scene_model, T_true);
      CHECK(e.rotation * deg < 3.0);
      CHECK(e.translation < 0.002);
      CHECK(r.verification.scene_inlier_ratio > 0.95);
      CHECK_FALSE(resolve_turn(model_cloud, axis, view.seen.points, segment, T_true, {}, {}, {}, ev).changed);
    }
  }
  SECTION("the handle hidden behind the body: a turn that hides it, the one the correspondences agree with") {
    // seen from the side, the handle straight behind the body
    const Eigen::Matrix4f T_true = make_pose(Eigen::Vector3f::UnitX(), -pi / 2, Eigen::Vector3f(0.f, 0.f, 0.6f)) *
                                   make_pose(Eigen::Vector3f::UnitZ(), -pi / 2, Eigen::Vector3f::Zero());
    REQUIRE(handle_away(T_true));
    const CameraView view = look_at(model, T_true);
    const IndexedCloud<KdTreeIndex> segment(view.seen);
    TurnEvidence ev;
    ev.depth = &view.depth;
    const Eigen::Matrix4f T_front = T_true * axis.turn(pi);  // the handle in front of the body, where the
                                                             // sensor saw the body behind it
    const TurnResult hidden = resolve_turn(model_cloud, axis, view.seen.points, segment, T_front, {}, {}, {}, ev);
    REQUIRE(hidden.changed);
    CHECK(handle_away(hidden.T_scene_model));
    CHECK_FALSE(resolve_turn(model_cloud, axis, view.seen.points, segment, T_true, {}, {}, {}, ev).changed);

    // keypoint pairs on the body that agree with the true pose
    const Eigen::Matrix3Xf model_kp = body_keypoints();
    const Eigen::Matrix3Xf scene_kp = transform_points(T_true, model_kp);
    ev.scene_keypoints = &scene_kp;
    ev.model_keypoints = &model_kp;
    const TurnResult agreed = resolve_turn(model_cloud, axis, view.seen.points, segment, T_front, {}, {}, {}, ev);
    REQUIRE(agreed.changed);
    CHECK(agreed.turn == 12);
    CHECK(pose_error(agreed.T_scene_model, T_true).rotation * deg < 3.0);
    // pairs that agree with a plausible turn other than the pose (one step, 15 degrees, on): that turn is taken,
    // and ICP, which the hidden handle leaves loose about the axis, keeps it
    const Eigen::Matrix3Xf scene_kp_turned = transform_points(Eigen::Matrix4f(T_true * axis.turn(pi / 12)), model_kp);
    ev.scene_keypoints = &scene_kp_turned;
    const TurnResult step = resolve_turn(model_cloud, axis, view.seen.points, segment, T_true, {}, {}, {}, ev);
    REQUIRE(step.changed);
    CHECK(step.turn == 1);
    CHECK(std::abs(pose_error(step.T_scene_model, T_true).rotation * deg - 15.0) < 3.0);
    // pairs that agree with no turn: the plausible pose stays
    const Eigen::Matrix3Xf scene_kp_far = scene_kp.colwise() + Eigen::Vector3f(0.f, 0.f, 0.1f);
    ev.scene_keypoints = &scene_kp_far;
    CHECK_FALSE(resolve_turn(model_cloud, axis, view.seen.points, segment, T_true, {}, {}, {}, ev).changed);
    ev.scene_keypoints = &scene_kp;
    const Eigen::Matrix3Xf wrong_kp = Eigen::Matrix3Xf::Zero(3, 2);
    ev.model_keypoints = &wrong_kp;
    CHECK_THROWS_AS(resolve_turn(model_cloud, axis, view.seen.points, segment, T_front, {}, {}, {}, ev),
                    c2f::invalid_argument);
  }
  SECTION("the handle hidden: the print on the body picks the turn the shape cannot") {
    const Eigen::Matrix4f T_true = make_pose(Eigen::Vector3f::UnitX(), -pi / 2, Eigen::Vector3f(0.f, 0.f, 0.6f)) *
                                   make_pose(Eigen::Vector3f::UnitZ(), -pi / 2, Eigen::Vector3f::Zero());
    const CameraView view = look_at(model, T_true);
    const IndexedCloud<KdTreeIndex> segment(view.seen);
    // a red block and a blue band on a white body, by the angle about the axis and the height (model frame),
    // both on the side in view (about 180 degrees from the handle)
    auto print = [&](const Eigen::Vector3f& q) -> Eigen::Vector3f {
      const float a = std::atan2(q.y(), q.x());
      if (q.z() > 0.03f && q.z() < 0.08f && a > 1.9f && a < 2.7f) return {0.8f, 0.1f, 0.1f};
      if (q.z() > 0.085f && q.z() < 0.095f && a > -2.8f && a < -2.0f) return {0.1f, 0.2f, 0.8f};
      return {0.9f, 0.9f, 0.9f};
    };
    Eigen::Matrix3Xf model_rgb(3, model.points.cols()), plain_model = model_rgb;
    for (Eigen::Index i = 0; i < model.points.cols(); ++i) model_rgb.col(i) = print(model.points.col(i));
    plain_model.setConstant(0.9f);
    // the scene's colours under other light: a gain and an offset, and noise
    const Eigen::Matrix4f T_back = inverse_pose(T_true);
    Eigen::Matrix3Xf scene_rgb(3, view.seen.points.cols()), plain_scene = scene_rgb;
    std::mt19937 rng(5);
    std::normal_distribution<float> noise(0.f, 0.02f);
    for (Eigen::Index i = 0; i < scene_rgb.cols(); ++i) {
      const Eigen::Vector3f q = T_back.topLeftCorner<3, 3>() * view.seen.points.col(i) + T_back.topRightCorner<3, 1>();
      scene_rgb.col(i) =
          (0.7f * print(q) + Eigen::Vector3f::Constant(0.05f) + Eigen::Vector3f(noise(rng), noise(rng), noise(rng)))
              .cwiseMax(0.f)
              .cwiseMin(1.f);
      plain_scene.col(i) = (Eigen::Vector3f::Constant(0.68f) + Eigen::Vector3f(noise(rng), noise(rng), noise(rng)))
                               .cwiseMax(0.f)
                               .cwiseMin(1.f);
    }
    TurnEvidence ev;
    ev.depth = &view.depth;
    const Eigen::Matrix4f T_off = T_true * axis.turn(pi / 6);  // two steps on: the handle still hidden
    REQUIRE(handle_away(T_off));
    CHECK_FALSE(resolve_turn(model_cloud, axis, view.seen.points, segment, T_off, {}, {}, {}, ev).changed);
    ev.scene_colours = &scene_rgb;
    ev.model_colours = &model_rgb;
    // the segment indexed must be the points given, one for one (colours are per point)
    const IndexedCloud<KdTreeIndex> part(Eigen::Matrix3Xf(view.seen.points.leftCols(100)),
                                         Eigen::Matrix3Xf(view.seen.normals.leftCols(100)));
    CHECK_THROWS_WITH(resolve_turn(model_cloud, axis, view.seen.points, part, T_off, {}, {}, {}, ev),
                      Catch::Contains("points indexed but"));
    // a turn's scene-side searches give its colour pairs: the agreement of searching them again
    std::size_t agreeing = 0, finite = 0;
    const std::size_t step = detail::colour_step(view.seen.points.cols(), RevolutionParams{}.max_points);
    for (std::size_t k = 0; k < 24; k += 3) {
      const Eigen::Matrix4f Tk = detail::turned_pose(T_off, axis, k, 24);
      std::vector<std::size_t> nearest;
      detail::turn_score(model_cloud, segment, Tk, {}, {}, ev, &nearest, step);
      const double of_pairs = detail::colour_correlation_of(nearest, step, model_rgb, scene_rgb);
      const double searched =
          detail::colour_correlation(model_cloud, model_rgb, view.seen.points, scene_rgb, Tk,
                                     VerificationParams{}.inlier_distance, RevolutionParams{}.max_points);
      INFO("turn " << k);
      CHECK(std::isnan(of_pairs) == std::isnan(searched));  // NaN: too few pairs, or a plain part in view
      if (std::isnan(searched)) continue;
      CHECK(of_pairs == Approx(searched).margin(1e-12));
      ++finite;
      agreeing += searched > 0.25;
    }
    CHECK(finite >= 4);
    CHECK(agreeing >= 1);  // the print agrees with some turns, not with all
    CHECK(agreeing < finite);
    const TurnResult back = resolve_turn(model_cloud, axis, view.seen.points, segment, T_off, {}, {}, {}, ev);
    REQUIRE(back.changed);
    CHECK(back.turn == 22);
    CHECK(pose_error(back.T_scene_model, T_true).rotation * deg < 3.0);
    // from the truth: at most a fine turn by the print (which ICP leaves loose), no step
    const TurnResult stays = resolve_turn(model_cloud, axis, view.seen.points, segment, T_true, {}, {}, {}, ev);
    CHECK((!stays.changed || stays.turn == 0));
    if (stays.changed) CHECK(pose_error(stays.T_scene_model, T_true).rotation * deg < 3.0);
    // between two steps (37 degrees off): the step, then the fine turn, back within 3 degrees
    const TurnResult between = resolve_turn(model_cloud, axis, view.seen.points, segment,
                                            Eigen::Matrix4f(T_true * axis.turn(37.f / deg)), {}, {}, {}, ev);
    REQUIRE(between.changed);
    CHECK(pose_error(between.T_scene_model, T_true).rotation * deg < 3.0);
    // the print outvotes correspondences that agree with a turn it rules out (one step on)
    const Eigen::Matrix3Xf model_kp = body_keypoints();
    const Eigen::Matrix3Xf scene_kp = transform_points(Eigen::Matrix4f(T_true * axis.turn(pi / 12)), model_kp);
    ev.scene_keypoints = &scene_kp;
    ev.model_keypoints = &model_kp;
    const TurnResult outvoted = resolve_turn(model_cloud, axis, view.seen.points, segment, T_off, {}, {}, {}, ev);
    REQUIRE(outvoted.changed);
    CHECK(outvoted.turn == 22);
    // a plain body says nothing: as without colours, the plausible pose stays
    ev.scene_keypoints = ev.model_keypoints = nullptr;
    ev.scene_colours = &plain_scene;
    ev.model_colours = &plain_model;
    CHECK_FALSE(resolve_turn(model_cloud, axis, view.seen.points, segment, T_off, {}, {}, {}, ev).changed);
    // an exact surface of revolution (the body without its handle): only the print tells its turns apart
    const PointNormalCloud can = mug_cloud(false);
    const IndexedCloud<KdTreeIndex> can_cloud(can);
    const RevolutionAxis can_axis = find_revolution_axis(can_cloud);
    REQUIRE(can_axis.found);
    REQUIRE(can_axis.min_overlap > 0.99);
    const CameraView can_view = look_at(can, T_true);
    const IndexedCloud<KdTreeIndex> can_segment(can_view.seen);
    Eigen::Matrix3Xf can_rgb(3, can.points.cols()), can_scene_rgb(3, can_view.seen.points.cols());
    for (Eigen::Index i = 0; i < can_rgb.cols(); ++i) can_rgb.col(i) = print(can.points.col(i));
    for (Eigen::Index i = 0; i < can_scene_rgb.cols(); ++i)
      can_scene_rgb.col(i) =
          0.7f * print(T_back.topLeftCorner<3, 3>() * can_view.seen.points.col(i) + T_back.topRightCorner<3, 1>());
    TurnEvidence cev;
    cev.depth = &can_view.depth;
    const Eigen::Matrix4f can_off = T_true * can_axis.turn(pi / 6);
    CHECK_FALSE(resolve_turn(can_cloud, can_axis, can_view.seen.points, can_segment, can_off, {}, {}, {}, cev).changed);
    cev.scene_colours = &can_scene_rgb;
    cev.model_colours = &can_rgb;
    const TurnResult can_back =
        resolve_turn(can_cloud, can_axis, can_view.seen.points, can_segment, can_off, {}, {}, {}, cev);
    REQUIRE(can_back.changed);
    CHECK(pose_error(can_back.T_scene_model, T_true).rotation * deg < 3.0);
    // colours must come one per point, and for both sides
    const Eigen::Matrix3Xf short_rgb = scene_rgb.leftCols(10);
    ev.scene_colours = &short_rgb;
    CHECK_THROWS_WITH(resolve_turn(model_cloud, axis, view.seen.points, segment, T_off, {}, {}, {}, ev),
                      Catch::Contains("colours for 10"));
    ev.scene_colours = &scene_rgb;
    ev.model_colours = nullptr;
    CHECK_THROWS_WITH(resolve_turn(model_cloud, axis, view.seen.points, segment, T_off, {}, {}, {}, ev),
                      Catch::Contains("go together"));
  }
}
