// The normal histogram (Eq. 6-8) and the pose verifier against ground truth.
#include <catch2/catch.hpp>
#include <random>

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

TEST_CASE("the verifier's inlier ratios computed alone equal verify_pose's", "[verification]") {
  examples::SyntheticSceneParams sp;
  sp.clutter = 0.0;
  const examples::SyntheticSceneWorld world(sp);
  for (std::size_t o = 0; o < 3; ++o) {
    const examples::SyntheticScene sc = world.scene({o}, 60 + o);
    const IndexedCloud<> model(world.models()[o].dense);
    const IndexedCloud<> segment(sc.segments[0].points, sc.segments[0].normals);
    for (const float shift : {0.0f, 0.003f, 0.02f, 1.0f}) {  // 1 m: nothing explained
      Eigen::Matrix4f T = sc.T_scene_model[0];
      T(0, 3) += shift;
      for (const float support : {0.0f, 0.01f}) {
        VerificationParams vp;
        vp.support_distance = support;
        const VerificationResult v = verify_pose(model, segment, T, vp);
        INFO("object " << o << " shift " << shift << " support " << support);
        CHECK(detail::model_inlier_ratio(model, segment, T, vp) == v.model_inlier_ratio);
        CHECK(detail::scene_inlier_ratio(model, segment, T, vp) == v.scene_inlier_ratio);
        if (shift == 0.0f) CHECK(v.model_inlier_ratio > 0.3);  // the segment shows part of the model
        if (shift == 1.0f) CHECK(v.model_inlier_ratio == 0.0);
      }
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

TEST_CASE("free space: the intrinsics of an organized cloud, and model points the depth image sees through",
          "[verification][free_space]") {
  // a wall at z = 1 m seen by a 160 x 120 pinhole camera
  const int w = 160, h = 120;
  const float fx = 130.0f, fy = 131.0f, cx = 79.5f, cy = 60.25f;
  Eigen::Matrix3Xf xyz(3, w * h);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const float z = 1.0f;
      xyz.col(v * w + u) = Eigen::Vector3f((float(u) - cx) / fx * z, (float(v) - cy) / fy * z, z);
    }
  xyz.col(5).setConstant(std::numeric_limits<float>::quiet_NaN());
  const c2f::DepthImage img = c2f::DepthImage::from_organized(xyz, w, h);
  CHECK(img.fx == Approx(fx).epsilon(1e-4));
  CHECK(img.fy == Approx(fy).epsilon(1e-4));
  CHECK(img.cx == Approx(cx).margin(1e-3));
  CHECK(img.cy == Approx(cy).margin(1e-3));
  CHECK(std::isnan(img.at(5, 0)));
  // a 10 cm patch facing the camera (normals towards -z)
  Eigen::Matrix3Xf patch(3, 121), normals(3, 121);
  for (int i = 0; i < 121; ++i) {
    patch.col(i) = Eigen::Vector3f(0.01f * float(i % 11) - 0.05f, 0.01f * float(i / 11) - 0.05f, 0.0f);
    normals.col(i) = Eigen::Vector3f(0, 0, -1);
  }
  auto at_depth = [](float z) { return Eigen::Isometry3f(Eigen::Translation3f(0, 0, z)).matrix(); };
  const c2f::FreeSpaceResult on = c2f::free_space_check(patch, normals, at_depth(1.0f), img);
  CHECK(on.tested == 121);
  CHECK(on.explained == 121);
  CHECK(on.violations == 0);
  // 5 cm in front of the wall: the sensor saw the wall through it
  const c2f::FreeSpaceResult front = c2f::free_space_check(patch, normals, at_depth(0.95f), img);
  CHECK(front.violation_ratio() == Approx(1.0));
  // behind the wall: hidden, no evidence either way
  const c2f::FreeSpaceResult behind = c2f::free_space_check(patch, normals, at_depth(1.05f), img);
  CHECK(behind.violations == 0);
  CHECK(behind.explained == 0);
  // turned away from the camera (the inner floor of an upside-down cup): the sensor would have seen it all
  // the same, so it is tested; only when back faces are left out it is not
  const c2f::FreeSpaceResult away = c2f::free_space_check(patch, -normals, at_depth(0.95f), img);
  CHECK(away.tested == 121);
  CHECK(away.violations == 121);
  CHECK(c2f::free_space_check(patch, -normals, at_depth(1.05f), img).violations == 0);
  c2f::FreeSpaceParams front_only;
  front_only.back_faces = false;
  CHECK(c2f::free_space_check(patch, -normals, at_depth(0.95f), img, front_only).tested == 0);
  CHECK(c2f::free_space_check(patch, normals, at_depth(0.95f), img, front_only).violations == 121);
  // an outline: the wall steps back from 1 m to 1.2 m at column 80; a point at 1 m that rounds onto column 80
  // (an object's edge) has the near wall beside it: a violation at its pixel alone, explained with the window
  c2f::DepthImage step = img;
  for (int v = 0; v < h; ++v)
    for (int u = 80; u < w; ++u) step.depth[std::size_t(v * w + u)] = 1.2f;
  Eigen::Matrix3Xf edge(3, 1), edge_n(3, 1);
  edge.col(0) = Eigen::Vector3f((80.f - cx) / fx, (30.f - cy) / fy, 1.0f);
  edge_n.col(0) = Eigen::Vector3f(0, 0, -1);
  const Eigen::Matrix4f I = Eigen::Matrix4f::Identity();
  c2f::FreeSpaceParams pixel_only;
  pixel_only.window = 0;
  CHECK(c2f::free_space_check(edge, edge_n, I, step, pixel_only).violations == 1);
  CHECK(c2f::free_space_check(edge, edge_n, I, step).violations == 0);
  CHECK(c2f::free_space_check(edge, edge_n, I, step).explained == 1);
  // ... while a point well inside the far part stays a violation with the window
  edge.col(0) = Eigen::Vector3f((120.f - cx) / fx, (30.f - cy) / fy, 1.0f);
  CHECK(c2f::free_space_check(edge, edge_n, I, step).violations == 1);
  pixel_only.window = -1;
  CHECK_THROWS_AS(c2f::free_space_check(edge, edge_n, I, step, pixel_only), c2f::invalid_argument);
  // grazing normals (in the image plane) are not tested either way
  Eigen::Matrix3Xf sideways = Eigen::Matrix3Xf::Zero(3, 121);
  sideways.row(0).setOnes();
  CHECK(c2f::free_space_check(patch, sideways, at_depth(0.95f), img).tested == 0);
  CHECK_THROWS_AS(c2f::DepthImage::from_organized(xyz, w + 1, h), c2f::invalid_argument);
  // the same cloud moved out of the camera frame is refused
  Eigen::Matrix3Xf moved = Eigen::AngleAxisf(0.5f, Eigen::Vector3f::UnitX()).toRotationMatrix() * xyz;
  moved.colwise() += Eigen::Vector3f(0, 0, 0.3f);
  CHECK_THROWS_WITH(c2f::DepthImage::from_organized(moved, w, h), Catch::Contains("not in a pinhole camera"));
  // one outlier pixel (a point far off its ray) is left out, not taken for a cloud outside a camera frame:
  // the intrinsics stay exact and the check stays on
  Eigen::Matrix3Xf flying = xyz;
  flying.col(60 * w + 40) = Eigen::Vector3f(3.0f, -2.0f, 0.4f);
  const c2f::DepthImage robust = c2f::DepthImage::from_organized(flying, w, h);
  CHECK(robust.outliers == 1);
  CHECK(std::isnan(robust.at(40, 60)));
  CHECK(robust.fx == Approx(fx).epsilon(1e-4));
  CHECK(robust.cy == Approx(cy).margin(1e-3));
  CHECK(img.outliers == 0);
}

namespace {
struct SupportHyp {
  std::size_t object = 0;
  Eigen::Matrix4f T_scene_model = Eigen::Matrix4f::Identity();
  double score = 0.0;
  std::size_t support = 0;
};
}  // namespace

TEST_CASE("an image of the nearest depths over the window gives free_space_check's results in one read a point",
          "[verification][free_space]") {
  // steps, slopes and holes (NaN) in a 64 x 48 image, a patch in front of it, beside it and across its edges
  c2f::DepthImage img;
  img.width = 64, img.height = 48, img.fx = 60.0f, img.fy = 61.0f, img.cx = 31.5f, img.cy = 23.5f;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  for (int v = 0; v < img.height; ++v)
    for (int u = 0; u < img.width; ++u)
      img.depth.push_back(unit(rng) < 0.15f ? std::numeric_limits<float>::quiet_NaN()
                                            : (u < 30 ? 1.0f : 1.1f) + 0.002f * float(v) + 0.01f * unit(rng));
  Eigen::Matrix3Xf patch(3, 400), normals(3, 400);
  for (int i = 0; i < 400; ++i) {
    patch.col(i) = Eigen::Vector3f(0.012f * float(i % 20) - 0.12f, 0.012f * float(i / 20) - 0.12f, 0.0f);
    normals.col(i) = Eigen::Vector3f(0.2f * unit(rng) - 0.1f, 0.2f * unit(rng) - 0.1f, -1.0f).normalized();
  }
  for (int window = 0; window <= 2; ++window) {
    c2f::FreeSpaceParams fp;
    fp.window = window;
    const c2f::DepthImage nearest = img.nearest_over(window);
    CHECK(nearest.nearest_window == window);
    std::size_t tested = 0, violations = 0;
    for (float z : {0.9f, 1.0f, 1.05f, 1.12f})
      for (float x : {-0.3f, 0.0f, 0.08f, 0.4f}) {
        const Eigen::Matrix4f T = Eigen::Isometry3f(Eigen::Translation3f(x, 0.05f, z)).matrix();
        const c2f::FreeSpaceResult a = c2f::free_space_check(patch, normals, T, img, fp);
        const c2f::FreeSpaceResult b = c2f::free_space_check(patch, normals, T, nearest, fp);
        INFO("window " << window << ", x " << x << ", z " << z);
        CHECK(a.tested == b.tested);
        CHECK(a.explained == b.explained);
        CHECK(a.violations == b.violations);
        tested += a.tested, violations += a.violations;
      }
    CHECK(tested > 1000);  // the poses test points, and some of them see through the patch
    CHECK(violations > 100);
    // an image of nearest depths goes with its own window only, and is not filtered again
    c2f::FreeSpaceParams other;
    other.window = window + 1;
    if (window > 0) {
      CHECK_THROWS_WITH(c2f::free_space_check(patch, normals, Eigen::Matrix4f::Identity(), nearest, other),
                        Catch::Contains("nearest depths over a window of"));
      CHECK_THROWS_AS(nearest.nearest_over(1), c2f::invalid_argument);
    }
  }
  CHECK_THROWS_AS(img.nearest_over(-1), c2f::invalid_argument);
  // every pixel against the smallest finite depth of its window clipped to the image, on images smaller than the
  // window too, with infinite depths (no measurement either)
  for (const int w : {64, 5, 2}) {
    c2f::DepthImage small;
    small.width = w, small.height = w == 2 ? 1 : 3;
    for (int i = 0; i < small.width * small.height; ++i)
      small.depth.push_back(i % 7 == 3    ? std::numeric_limits<float>::quiet_NaN()
                            : i % 11 == 5 ? std::numeric_limits<float>::infinity()
                                          : 1.0f + unit(rng));
    for (int window = 0; window <= 3; ++window) {
      const c2f::DepthImage n = small.nearest_over(window);
      for (int v = 0; v < small.height; ++v)
        for (int u = 0; u < small.width; ++u) {
          float z = std::numeric_limits<float>::infinity();
          for (int vv = v - window; vv <= v + window; ++vv)
            for (int uu = u - window; uu <= u + window; ++uu)
              if (uu >= 0 && vv >= 0 && uu < small.width && vv < small.height && std::isfinite(small.at(uu, vv)))
                z = std::min(z, small.at(uu, vv));
          INFO("width " << w << ", window " << window << ", pixel " << u << ", " << v);
          if (std::isfinite(z))
            CHECK(n.at(u, v) == z);
          else
            CHECK(std::isnan(n.at(u, v)));
        }
    }
  }
  c2f::DepthImage torn = img;
  torn.depth.pop_back();
  CHECK_THROWS_WITH(torn.nearest_over(1), Catch::Contains("depths for 64 x 48 pixels"));
  CHECK(img.nearest_over(1000).at(0, 0) == img.nearest_over(200).at(0, 0));  // a window past the image
  // a pixel whose whole window has no depth stays without one
  c2f::DepthImage holes = img;
  for (int v = 10; v < 15; ++v)
    for (int u = 10; u < 15; ++u)
      holes.depth[std::size_t(v * holes.width + u)] = std::numeric_limits<float>::quiet_NaN();
  CHECK(std::isnan(holes.nearest_over(2).at(12, 12)));
  CHECK(std::isfinite(holes.nearest_over(2).at(9, 12)));
}

TEST_CASE("drop_outsupported: of competing poses of one instance, clearly better-supported wins close scores",
          "[verification][support]") {
  const Eigen::AlignedBox3f box(Eigen::Vector3f(-0.05f, -0.05f, 0.0f), Eigen::Vector3f(0.05f, 0.05f, 0.1f));
  auto box_of = [&](std::size_t) { return box; };
  auto support_of = [](const SupportHyp& h) { return h.support; };
  const Eigen::Vector3f at(0.1f, 0.0f, 0.8f);
  const SupportHyp turned{0, make_pose(Eigen::Vector3f::UnitZ(), 1.57f, at), 0.830, 11};  // a mug turned 90 deg
  const SupportHyp right{0, make_pose(Eigen::Vector3f::UnitZ(), 0.0f, at), 0.785, 33};
  const SupportParams on{0.1, 1.5};
  const NmsParams nms;
  auto run = [&](std::vector<SupportHyp> h, const SupportParams& p) {
    return drop_outsupported(std::move(h), box_of, support_of, p, nms, 0.3);
  };
  std::vector<SupportHyp> r = run({turned, right}, on);
  REQUIRE(r.size() == 1);
  CHECK(r[0].support == 33);
  r = run({right, turned}, on);  // input order does not matter
  REQUIRE(r.size() == 1);
  CHECK(r[0].support == 33);
  CHECK(run({turned, right}, SupportParams{0.0, 1.5}).size() == 2);  // off
  SupportHyp weak = right;
  weak.support = 15;  // less than 1.5 x 11
  CHECK(run({turned, weak}, on).size() == 2);
  SupportHyp low = right;
  low.score = 0.70;  // more than 0.1 below
  CHECK(run({turned, low}, on).size() == 2);
  SupportHyp other = right;
  other.object = 1;  // another object: scene consistency decides, not this
  CHECK(run({turned, other}, on).size() == 2);
  SupportHyp near = right;
  near.T_scene_model = make_pose(Eigen::Vector3f::UnitZ(), 1.5f, at);  // 4 degrees from `turned`: a duplicate
  CHECK(run({turned, near}, on).size() == 2);
  SupportHyp apart = right;
  apart.T_scene_model = make_pose(Eigen::Vector3f::UnitZ(), 0.0f, Eigen::Vector3f(0.5f, 0.0f, 0.8f));  // no overlap
  CHECK(run({turned, apart}, on).size() == 2);
  CHECK_THROWS_AS(run({turned}, SupportParams{0.1, 0.5}), c2f::invalid_argument);
}

TEST_CASE("uniform_sample refuses a radius too small for its points' integer cells", "[sampling][untrusted]") {
  Eigen::Matrix3Xf p = Eigen::Matrix3Xf::Random(3, 10);
  CHECK(!c2f::uniform_sample(p, 0.01f).empty());
  CHECK_THROWS_WITH(c2f::uniform_sample(p, 1e-20f), Catch::Contains("too small"));
  p(0, 3) = 1e30f;  // a far point: p / radius would overflow the 64-bit cell coordinates (undefined behaviour)
  CHECK_THROWS_WITH(c2f::uniform_sample(p, 0.01f), Catch::Contains("too small"));
}
