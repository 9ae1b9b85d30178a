// Point pair features (PpfModel) and rendered views of complete point models (model_views.hpp), against
// synthetic shapes with known poses.
#include <catch2/catch.hpp>
#include <limits>
#include <random>

#include "c2f/core/pose.hpp"
#include "c2f/pipeline/model_views.hpp"
#include "c2f/registration/ppf.hpp"
#include "test_helpers.hpp"

using namespace c2f;

namespace {

// An asymmetric "L" of two boxes (one taller), sampled on its surface with outward normals [m].
PointNormalCloud l_shape(float step) {
  struct Box {
    Eigen::Vector3f lo, hi;
  };
  const Box boxes[2] = {{{0.f, 0.f, 0.f}, {0.12f, 0.04f, 0.05f}}, {{0.f, 0.04f, 0.f}, {0.04f, 0.09f, 0.09f}}};
  std::vector<Eigen::Vector3f> p, n;
  for (const Box& b : boxes)
    for (int axis = 0; axis < 3; ++axis)
      for (int side = 0; side < 2; ++side) {
        const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
        for (float s = b.lo[a1]; s <= b.hi[a1] + 1e-6f; s += step)
          for (float t = b.lo[a2]; t <= b.hi[a2] + 1e-6f; t += step) {
            Eigen::Vector3f q;
            q[axis] = side ? b.hi[axis] : b.lo[axis];
            q[a1] = s, q[a2] = t;
            // faces shared by the two boxes (inside the union) are left out
            const bool inside = q.y() > 0.039f && q.y() < 0.041f && q.x() < 0.04f - 1e-6f && q.z() < 0.05f + 1e-6f;
            if (inside) continue;
            Eigen::Vector3f nn = Eigen::Vector3f::Zero();
            nn[axis] = side ? 1.f : -1.f;
            p.push_back(q), n.push_back(nn);
          }
      }
  return test::cloud_of(p, n);
}

// the points of `model` that face a camera at the origin once posed by T, posed, with noise [m]
PointNormalCloud visible_part(const PointNormalCloud& model, const Eigen::Matrix4f& T, float sigma,
                              std::uint64_t seed) {
  std::mt19937 rng{std::uint32_t(seed)};
  std::normal_distribution<float> g(0.f, sigma);
  const Eigen::Matrix3Xf P = transform_points(T, model.points), N = transform_normals(T, model.normals);
  std::vector<Eigen::Index> keep;
  for (Eigen::Index i = 0; i < P.cols(); ++i)
    if (N.col(i).dot(P.col(i).normalized()) < -0.2f) keep.push_back(i);
  PointNormalCloud out;
  out.points.resize(3, Eigen::Index(keep.size()));
  out.normals.resize(3, Eigen::Index(keep.size()));
  for (std::size_t k = 0; k < keep.size(); ++k) {
    out.points.col(Eigen::Index(k)) = P.col(keep[k]) + Eigen::Vector3f(g(rng), g(rng), g(rng));
    out.normals.col(Eigen::Index(k)) = N.col(keep[k]);
  }
  return out;
}

}  // namespace

TEST_CASE("a point pair frame turns its normal onto +x, also a normal opposite to +x", "[registration][ppf]") {
  std::mt19937 rng{7};
  std::normal_distribution<float> g(0.f, 1.f);
  std::vector<Eigen::Vector3f> normals = {
      -Eigen::Vector3f::UnitX(),         Eigen::Vector3f::UnitX(),           Eigen::Vector3f(-1.f, 1e-4f, -2e-4f),
      Eigen::Vector3f(-1.f, 0.f, 6e-3f), Eigen::Vector3f(-1.f, 1e-20f, 0.f), Eigen::Vector3f(-1.f, -1e-3f, 0.f)};
  for (int i = 0; i < 200; ++i) normals.emplace_back(g(rng), g(rng), g(rng));
  const Eigen::Vector3f p(0.1f, -0.2f, 0.3f);
  for (const Eigen::Vector3f& n : normals) {
    const Eigen::Isometry3f T = detail::ppf_frame(p, n);
    const Eigen::Matrix3f R = T.linear();
    CHECK((R * n.normalized() - Eigen::Vector3f::UnitX()).norm() < 1e-5f);
    CHECK((R.transpose() * R - Eigen::Matrix3f::Identity()).norm() < 1e-5f);
    CHECK(R.determinant() == Approx(1.f).margin(1e-5));
    CHECK((T * p).norm() < 1e-6f);
    const Eigen::Vector3f axis = n.normalized().cross(Eigen::Vector3f::UnitX());
    if (axis.norm() > 1e-3f)  // the smallest turn: about n x x, which it leaves where it is
      CHECK((R * axis.normalized() - axis.normalized()).norm() < 1e-5f);
  }
}

TEST_CASE("approximate_diameter is exact for a box, within 15% for an L", "[registration][ppf]") {
  Eigen::Matrix3Xf box = 0.5f * (Eigen::Matrix3Xf::Random(3, 500).array() + 1.0f).matrix();  // in [0, 1]^3
  box.row(0) *= 0.12f, box.row(1) *= 0.04f, box.row(2) *= 0.05f;
  for (int i = 0; i < 8; ++i) box.col(i) = Eigen::Vector3f(i & 1 ? 0.12f : 0, i & 2 ? 0.04f : 0, i & 4 ? 0.05f : 0);
  CHECK(approximate_diameter(box) == Approx(std::sqrt(0.12 * 0.12 + 0.04 * 0.04 + 0.05 * 0.05)).epsilon(1e-6));
  const PointNormalCloud m = l_shape(0.004f);
  const double exact = std::sqrt(0.12 * 0.12 + 0.09 * 0.09 + 0.09 * 0.09);
  CHECK(approximate_diameter(m.points) <= exact + 1e-6);
  CHECK(approximate_diameter(m.points) >= 0.85 * exact);
  CHECK(approximate_diameter(Eigen::Matrix3Xf(3, 1)) == 0.0);
}

TEST_CASE("PPF votes recover the pose of an L-shaped object from its visible side, across noise",
          "[registration][ppf]") {
  const PointNormalCloud model = l_shape(0.003f);
  const double diameter = approximate_diameter(model.points);
  const PpfModel ppf(model.points, model.normals, diameter);
  REQUIRE(ppf.size() > 20);
  REQUIRE(ppf.num_pairs() > 0);
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    for (const float sigma : {0.0f, 0.001f}) {
      std::mt19937 rng{std::uint32_t(seed)};
      std::normal_distribution<float> g(0.f, 1.f);
      const Eigen::Matrix4f T = make_pose(Eigen::Vector3f(g(rng), g(rng), g(rng)), 1.0f + 0.5f * float(seed),
                                          Eigen::Vector3f(0.05f * g(rng), 0.05f * g(rng), 0.7f));
      const PointNormalCloud seen = visible_part(model, T, sigma, seed);
      const std::vector<PpfHypothesis> h = ppf.hypotheses(seen.points, seen.normals);
      REQUIRE(!h.empty());
      CHECK(h.size() <= ppf.params().max_hypotheses);
      for (std::size_t k = 1; k < h.size(); ++k) CHECK(h[k - 1].votes >= h[k].votes);
      // the best cluster is the true pose, to the quantisation of the votes (12 degrees, 5% of the diameter)
      const PoseError e = pose_error(h.front().T_scene_model, T);
      INFO("seed " << seed << " sigma " << sigma << ": " << e.translation * 1000 << " mm, " << e.rotation * 180 / M_PI
                   << " deg, votes " << h.front().votes);
      CHECK(e.translation < 0.1 * diameter);
      CHECK(e.rotation * 180 / M_PI < 15.0);
    }
  }
}

TEST_CASE("PPF refuses bad input and gives nothing for an empty region", "[registration][ppf]") {
  const PointNormalCloud model = l_shape(0.005f);
  CHECK_THROWS_AS(PpfModel(model.points, model.normals, 0.0), c2f::invalid_argument);
  CHECK_THROWS_AS(PpfModel(model.points, Eigen::Matrix3Xf(3, 2), 0.1), c2f::invalid_argument);
  PpfParams bad;
  bad.angle_steps = 2;
  CHECK_THROWS_AS(PpfModel(model.points, model.normals, 0.1, bad), c2f::invalid_argument);
  Eigen::Matrix3Xf nan = model.points;
  nan(0, 0) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(PpfModel(nan, model.normals, 0.1), c2f::invalid_argument);
  const PpfModel ppf(model.points, model.normals, 0.16);
  CHECK(ppf.hypotheses(Eigen::Matrix3Xf(3, 0), Eigen::Matrix3Xf(3, 0)).empty());
  CHECK_THROWS_AS(ppf.hypotheses(model.points, Eigen::Matrix3Xf(3, 1)), c2f::invalid_argument);
}

TEST_CASE("rendered views of a point model lie on its surface, face the camera, and the sphere is covered",
          "[pipeline][model_views]") {
  // a sphere of radius 5 cm around (0.3, 0, 0) (its origin far from its points), points only, no normals
  const float radius = 0.05f;
  const std::vector<Eigen::Vector3f> dirs = sphere_directions(3000);
  Eigen::Matrix3Xf pts(3, Eigen::Index(dirs.size()));
  for (std::size_t i = 0; i < dirs.size(); ++i)
    pts.col(Eigen::Index(i)) = Eigen::Vector3f(0.3f, 0, 0) + radius * dirs[i];
  ModelViewParams p;
  p.num_views = 6;
  const std::vector<ModelView> views = render_model_views(pts, Eigen::Matrix3Xf(), p);
  REQUIRE(views.size() == 6);
  for (const ModelView& v : views) {
    std::size_t n = 0;
    double worst = 0;
    for (int y = 0; y < v.camera.height; ++y)
      for (int x = 0; x < v.camera.width; ++x) {
        const std::size_t k = std::size_t(y) * std::size_t(v.camera.width) + std::size_t(x);
        if (!std::isfinite(v.depth[k])) continue;
        ++n;
        const Eigen::Vector3f q = v.point(x, y);
        const Eigen::Vector3f m = Eigen::Isometry3f(v.T_view_model).inverse() * q;  // back into the model frame
        worst = std::max(worst, double(std::abs((m - Eigen::Vector3f(0.3f, 0, 0)).norm() - radius)));
        CHECK(v.normals[k].dot(q) < 0.0f);  // towards the camera
      }
    // the disc of the sphere's silhouette: pi (f r / z)^2 pixels at the camera's distance (0.5 m: the minimum)
    const double expected = M_PI * std::pow(p.camera.fx * radius / 0.5, 2);
    INFO("pixels " << n << " expected ~" << expected << ", worst distance from the sphere " << worst * 1000 << " mm");
    CHECK(double(n) > 0.85 * expected);
    CHECK(double(n) < 1.15 * expected);
    CHECK(worst < 0.002);  // the discs are tangent planes: their rims stand off a curved surface a little
  }
  // a complete model faces every direction; one side of it (a recorded view) fewer than the 90% that
  // training asks (a hemisphere's normals are within 45 degrees of 81% of the directions)
  CHECK(surface_coverage(pts) > 0.95);
  std::vector<Eigen::Index> half;
  for (Eigen::Index i = 0; i < pts.cols(); ++i)
    if (pts(2, i) > 0.0f) half.push_back(i);
  Eigen::Matrix3Xf cap(3, Eigen::Index(half.size()));
  for (std::size_t k = 0; k < half.size(); ++k) cap.col(Eigen::Index(k)) = pts.col(half[k]);
  CHECK(surface_coverage(cap) < 0.9);
}

TEST_CASE("model views refuse bad input", "[pipeline][model_views]") {
  const Eigen::Matrix3Xf few = Eigen::Matrix3Xf::Random(3, 4);
  CHECK_THROWS_AS(render_model_views(few), c2f::invalid_argument);
  Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 100);
  ModelViewParams p;
  p.num_views = 0;
  CHECK_THROWS_AS(render_model_views(pts, Eigen::Matrix3Xf(), p), c2f::invalid_argument);
  p = {};
  p.camera.width = 0;
  CHECK_THROWS_AS(render_model_views(pts, Eigen::Matrix3Xf(), p), c2f::invalid_argument);
  CHECK_THROWS_AS(render_model_views(pts, Eigen::Matrix3Xf(3, 3)), c2f::invalid_argument);
  pts(1, 7) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(render_model_views(pts), c2f::invalid_argument);
  CHECK_THROWS_AS(sphere_directions(0), c2f::invalid_argument);
}

TEST_CASE("radii that follow the models' size, and millimetre models told from metre ones", "[pipeline][model_views]") {
  // YCB-Video's median diameter is 0.174 m: SHOT 4.4 cm (a quarter), keypoints 1.1 cm (a quarter of that)
  const SizeRadii r = radii_for_size({0.172, 0.267, 0.174, 0.12, 0.089, -1.0});
  CHECK(r.median_diameter == Approx(0.172));
  CHECK(r.shot_radius == Approx(0.043f));
  CHECK(r.keypoint_radius == Approx(0.011f));
  CHECK(radii_for_size({0.01}).shot_radius == Approx(0.01f));  // at least 1 cm
  CHECK(radii_for_size({5.0}).shot_radius == Approx(0.1f));    // at most 10 cm
  CHECK_THROWS_AS(radii_for_size({0.0, std::numeric_limits<double>::quiet_NaN()}), c2f::invalid_argument);
  Eigen::Matrix3Xf mm = 100.0f * Eigen::Matrix3Xf::Random(3, 50);  // +-100 units
  CHECK(model_units(mm) == 1e-3);
  CHECK(model_units(Eigen::Matrix3Xf(1e-3f * mm)) == 1.0);
  CHECK(model_units(Eigen::Matrix3Xf(3, 0)) == 1.0);
}
