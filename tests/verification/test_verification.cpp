// The normal histogram (Eq. 6-8) and the pose verifier against ground truth.
#include <catch2/catch.hpp>

#include "../examples/common/synthetic_scene.hpp"
#include "c2f/c2f.hpp"

using namespace c2f;

TEST_CASE("normal histograms are normalised and intersect as Eq. 8", "[verification][histogram]") {
  Eigen::Matrix3Xf n(3, 4);
  n << 0, 0, 1, 0.6f,  //
      0, 0, 0, 0.8f,   //
      -1, -1, 0, 0;
  const NormalHistogram h = normal_histogram(n, 20);
  double sum = 0;
  for (double m : h.mass) sum += m;
  CHECK(sum == Approx(1.0));
  CHECK(h.count == 4);
  CHECK(h.mass[10 * 20 + 10] == Approx(0.5));  // (0, 0) twice of four
  CHECK(histogram_intersection(h, h) == Approx(1.0));
  Eigen::Matrix3Xf other(3, 1);
  other << -1, 0, 0;
  CHECK(histogram_intersection(h, normal_histogram(other, 20)) == Approx(0.0));
  Eigen::Matrix3Xf half(3, 2);
  half << 0, 1, 0, 0, -1, 0;
  CHECK(histogram_intersection(h, normal_histogram(half, 20)) == Approx(0.75));
  // zero normals are skipped; flipping towards the viewpoint removes the sign ambiguity
  Eigen::Matrix3Xf pts(3, 2), flip(3, 2);
  pts << 0, 0, 0, 0, 1, 1;
  flip << 0, 0, 0, 0, 1, 0;
  const NormalHistogram f = normal_histogram(flip, 20, &pts);
  CHECK(f.count == 1);
  CHECK_THROWS_AS(normal_histogram(n, 0), c2f::invalid_argument);
  CHECK_THROWS_AS(histogram_intersection(h, normal_histogram(n, 10)), c2f::invalid_argument);
}

TEST_CASE("the verifier scores the true pose above a 2 cm shift and a 20 degree rotation", "[verification]") {
  examples::SyntheticSceneParams sp;
  sp.clutter = 0.0;
  const examples::SyntheticSceneWorld world(sp);
  for (std::size_t o = 0; o < 3; ++o) {
    const examples::SyntheticScene sc = world.scene({o}, 40 + o);
    const IndexedCloud<> model(world.models()[o].dense);
    const IndexedCloud<> segment(sc.segments[0].points, sc.segments[0].normals);
    const Eigen::Matrix4f T = sc.T_scene_model[0];
    const VerificationResult good = verify_pose(model, segment, T);
    INFO("object " << o);
    CHECK(good.score > 0.5);
    CHECK(good.scene_inlier_ratio > 0.95);
    CHECK(good.score <= 1.0);
    for (int axis = 0; axis < 3; ++axis) {
      Eigen::Matrix4f shifted = T;
      shifted(axis, 3) += 0.02f;
      const VerificationResult s = verify_pose(model, segment, shifted);
      CHECK(s.score < good.score);
      CHECK(s.scene_inlier_ratio < good.scene_inlier_ratio);
      Eigen::Vector3f ax = Eigen::Vector3f::Zero();
      ax(axis) = 1;
      const Eigen::Vector3f centre = T.topRightCorner<3, 1>();  // rotate about the object's origin
      const Eigen::Matrix4f R = make_pose(ax, float(20 * M_PI / 180), Eigen::Vector3f::Zero());
      Eigen::Matrix4f rotated = T;
      rotated.topLeftCorner<3, 3>() = R.topLeftCorner<3, 3>() * T.topLeftCorner<3, 3>();
      rotated.topRightCorner<3, 1>() = centre;
      const VerificationResult r = verify_pose(model, segment, rotated);
      CHECK(r.score < good.score);
    }
  }
}

TEST_CASE("verify_pose rejects clouds without normals and bad poses", "[verification][errors]") {
  const IndexedCloud<> with(Eigen::Matrix3Xf::Random(3, 10), Eigen::Matrix3Xf::Ones(3, 10));
  const IndexedCloud<> without(Eigen::Matrix3Xf::Random(3, 10));
  CHECK_THROWS_WITH(verify_pose(without, with, Eigen::Matrix4f::Identity()), Catch::Contains("model needs"));
  CHECK_THROWS_WITH(verify_pose(with, without, Eigen::Matrix4f::Identity()), Catch::Contains("segment needs"));
  Eigen::Matrix4f nan = Eigen::Matrix4f::Identity();
  nan(0, 3) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(verify_pose(with, with, nan), c2f::invalid_argument);
}
