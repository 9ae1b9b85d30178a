// Umeyama, RANSAC and ICP against synthetic ground-truth poses across noise and outlier levels.
#include <catch2/catch.hpp>
#include <random>

#include "../examples/common/synthetic_scene.hpp"
#include "c2f/c2f.hpp"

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
