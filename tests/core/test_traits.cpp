#include <catch2/catch.hpp>

#include "c2f/core/descriptors.hpp"
#include "c2f/core/traits.hpp"

TEST_CASE("built-in clouds expose points and normals", "[core][traits]") {
  std::vector<Eigen::Vector3f> v{{1, 2, 3}, {4, 5, 6}};
  CHECK(c2f::traits::size(v) == 2);
  CHECK(c2f::traits::point(v, 1) == Eigen::Vector3f(4, 5, 6));
  Eigen::Matrix3Xf m(3, 2);
  m << 1, 4, 2, 5, 3, 6;
  CHECK(c2f::traits::size(m) == 2);
  CHECK(c2f::traits::point(m, 1) == Eigen::Vector3f(4, 5, 6));
  c2f::PointNormalCloud pn{m, Eigen::Matrix3Xf::Zero(3, 2)};
  pn.normals(2, 1) = 1;
  CHECK(c2f::traits::normal(pn, 1) == Eigen::Vector3f(0, 0, 1));
  STATIC_REQUIRE(c2f::traits::has_normals_v<c2f::PointNormalCloud>);
  STATIC_REQUIRE_FALSE(c2f::traits::has_normals_v<Eigen::Matrix3Xf>);
  STATIC_REQUIRE_FALSE(c2f::traits::is_cloud_v<int>);
}

TEST_CASE("built-in feature containers expose contiguous rows", "[core][traits]") {
  c2f::DescriptorMatrix d(2, 3);
  d << 1, 2, 3, 4, 5, 6;
  CHECK(c2f::traits::num_features(d) == 2);
  CHECK(c2f::traits::feature_dim(d) == 3);
  CHECK(c2f::traits::feature_row(d, 1)[2] == 6);
  Eigen::Matrix<float, Eigen::Dynamic, 352, Eigen::RowMajor> shot(4, 352);
  STATIC_REQUIRE(c2f::traits::feature_traits<decltype(shot)>::dim_at_compile_time == 352);
  CHECK(c2f::traits::feature_row(shot, 3) == shot.data() + 3 * 352);
  std::vector<std::array<float, 4>> arr{{1, 2, 3, 4}, {5, 6, 7, 8}};
  CHECK(c2f::traits::feature_dim(arr) == 4);
  CHECK(c2f::traits::feature_row(arr, 1)[0] == 5);
  const c2f::DescriptorView view = c2f::make_view(d);
  CHECK(c2f::traits::feature_row(view, 1)[0] == 4);
  STATIC_REQUIRE_FALSE(c2f::traits::is_features_v<Eigen::MatrixXf>);  // column-major rows are not contiguous
}

TEST_CASE("copy_descriptors checks values and dimension", "[core][errors]") {
  c2f::DescriptorMatrix d = c2f::DescriptorMatrix::Ones(3, 4);
  CHECK(c2f::copy_descriptors(d, "here").isApprox(d));
  CHECK_THROWS_WITH(c2f::copy_descriptors(d, "here", 5), Catch::Contains("here") && Catch::Contains("dimension 4"));
  d(1, 1) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(c2f::copy_descriptors(d, "here"), c2f::invalid_argument);
  CHECK_THROWS_AS(c2f::copy_descriptors(d, "here"), std::invalid_argument);  // derived from the standard one
}
