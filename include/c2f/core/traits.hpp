#pragma once
/// @file
/// Point-cloud and feature traits: how c2f reads a user's containers without copying them.
///
/// A cloud type C is usable when `c2f::traits::cloud_traits<C>` is specialised with
///   static std::size_t size(const C&);
///   static Eigen::Vector3f point(const C&, std::size_t i);
/// and optionally (then `has_normals_v<C>` is true)
///   static Eigen::Vector3f normal(const C&, std::size_t i);
///
/// A feature (descriptor) container F is usable when `c2f::traits::feature_traits<F>` is
/// specialised with
///   static std::size_t size(const F&);                 // number of descriptors
///   static std::size_t dim(const F&);                  // floats per descriptor
///   static const float* row(const F&, std::size_t i);  // contiguous descriptor i
/// The specialisations c2f ships also give `static constexpr int dim_at_compile_time` (Eigen::Dynamic when only
/// known at run time) for code that wants the width as a constant; no stage reads it, so a user's type may omit it.
/// Descriptors are read a whole row at a time, never per coordinate (352-D SHOT).

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <type_traits>
#include <vector>

#include "c2f/core/types.hpp"

namespace c2f::traits {

/// Primary template: not a cloud. Specialise it for your type.
template <class Cloud, class Enable = void>
struct cloud_traits;

/// Primary template: not a feature container. Specialise it for your type.
template <class Features, class Enable = void>
struct feature_traits;

// ---- detection ---------------------------------------------------------------------------------

template <class C, class = void>
struct is_cloud : std::false_type {};
template <class C>
struct is_cloud<C, std::void_t<decltype(cloud_traits<C>::size(std::declval<const C&>())),
                               decltype(cloud_traits<C>::point(std::declval<const C&>(), 0))>> : std::true_type {};
/// True when C has a usable cloud_traits specialisation.
template <class C>
inline constexpr bool is_cloud_v = is_cloud<C>::value;

template <class C, class = void>
struct has_normals : std::false_type {};
template <class C>
struct has_normals<C, std::void_t<decltype(cloud_traits<C>::normal(std::declval<const C&>(), 0))>> : std::true_type {};
/// True when cloud_traits<C> provides normal(c, i).
template <class C>
inline constexpr bool has_normals_v = has_normals<C>::value;

template <class F, class = void>
struct is_features : std::false_type {};
template <class F>
struct is_features<F, std::void_t<decltype(feature_traits<F>::size(std::declval<const F&>())),
                                  decltype(feature_traits<F>::dim(std::declval<const F&>())),
                                  decltype(feature_traits<F>::row(std::declval<const F&>(), 0))>> : std::true_type {};
/// True when F has a usable feature_traits specialisation.
template <class F>
inline constexpr bool is_features_v = is_features<F>::value;

// ---- free forwarders ---------------------------------------------------------------------------

/// Number of points of a cloud.
template <class Cloud>
std::size_t size(const Cloud& c) {
  static_assert(is_cloud_v<Cloud>, "c2f: specialise c2f::traits::cloud_traits<Cloud> (size, point)");
  return cloud_traits<Cloud>::size(c);
}
/// Point i of a cloud [m].
template <class Cloud>
Eigen::Vector3f point(const Cloud& c, std::size_t i) {
  static_assert(is_cloud_v<Cloud>, "c2f: specialise c2f::traits::cloud_traits<Cloud> (size, point)");
  return cloud_traits<Cloud>::point(c, i);
}
/// Normal i of a cloud (only for clouds with normals).
template <class Cloud>
Eigen::Vector3f normal(const Cloud& c, std::size_t i) {
  static_assert(has_normals_v<Cloud>, "c2f: this cloud type has no normals (cloud_traits<Cloud>::normal)");
  return cloud_traits<Cloud>::normal(c, i);
}

/// Number of descriptors.
template <class Features>
std::size_t num_features(const Features& f) {
  static_assert(is_features_v<Features>, "c2f: specialise c2f::traits::feature_traits<Features> (size, dim, row)");
  return feature_traits<Features>::size(f);
}
/// Floats per descriptor.
template <class Features>
std::size_t feature_dim(const Features& f) {
  static_assert(is_features_v<Features>, "c2f: specialise c2f::traits::feature_traits<Features> (size, dim, row)");
  return feature_traits<Features>::dim(f);
}
/// Pointer to the contiguous descriptor i.
template <class Features>
const float* feature_row(const Features& f, std::size_t i) {
  static_assert(is_features_v<Features>, "c2f: specialise c2f::traits::feature_traits<Features> (size, dim, row)");
  return feature_traits<Features>::row(f, i);
}

// ---- built-in clouds ---------------------------------------------------------------------------

template <class Alloc>
struct cloud_traits<std::vector<Eigen::Vector3f, Alloc>> {
  using C = std::vector<Eigen::Vector3f, Alloc>;
  static std::size_t size(const C& c) { return c.size(); }
  static Eigen::Vector3f point(const C& c, std::size_t i) { return c[i]; }
};

template <>
struct cloud_traits<Eigen::Matrix3Xf> {
  static std::size_t size(const Eigen::Matrix3Xf& c) { return static_cast<std::size_t>(c.cols()); }
  static Eigen::Vector3f point(const Eigen::Matrix3Xf& c, std::size_t i) { return c.col(Eigen::Index(i)); }
};

template <>
struct cloud_traits<PointNormalCloud> {
  static std::size_t size(const PointNormalCloud& c) { return static_cast<std::size_t>(c.points.cols()); }
  static Eigen::Vector3f point(const PointNormalCloud& c, std::size_t i) { return c.points.col(Eigen::Index(i)); }
  static Eigen::Vector3f normal(const PointNormalCloud& c, std::size_t i) { return c.normals.col(Eigen::Index(i)); }
};

// ---- built-in features -------------------------------------------------------------------------

/// Row-major float matrices (any fixed or dynamic column count), and Maps of them.
template <int Rows, int Cols, int Opt, int MaxR, int MaxC>
struct feature_traits<Eigen::Matrix<float, Rows, Cols, Opt, MaxR, MaxC>,
                      std::enable_if_t<(Opt & Eigen::RowMajor) != 0 || Cols == 1>> {
  using F = Eigen::Matrix<float, Rows, Cols, Opt, MaxR, MaxC>;
  static constexpr int dim_at_compile_time = Cols;
  static std::size_t size(const F& f) { return static_cast<std::size_t>(f.rows()); }
  static std::size_t dim(const F& f) { return static_cast<std::size_t>(f.cols()); }
  static const float* row(const F& f, std::size_t i) { return f.data() + i * static_cast<std::size_t>(f.cols()); }
};

template <int Rows, int Cols, int Opt, int MaxR, int MaxC, int MapOpt>
struct feature_traits<Eigen::Map<const Eigen::Matrix<float, Rows, Cols, Opt, MaxR, MaxC>, MapOpt>,
                      std::enable_if_t<(Opt & Eigen::RowMajor) != 0>> {
  using F = Eigen::Map<const Eigen::Matrix<float, Rows, Cols, Opt, MaxR, MaxC>, MapOpt>;
  static constexpr int dim_at_compile_time = Cols;
  static std::size_t size(const F& f) { return static_cast<std::size_t>(f.rows()); }
  static std::size_t dim(const F& f) { return static_cast<std::size_t>(f.cols()); }
  static const float* row(const F& f, std::size_t i) { return f.data() + i * static_cast<std::size_t>(f.cols()); }
};

/// std::vector of fixed-size float arrays (e.g. std::array<float, 352> for SHOT).
template <std::size_t N, class Alloc>
struct feature_traits<std::vector<std::array<float, N>, Alloc>> {
  using F = std::vector<std::array<float, N>, Alloc>;
  static constexpr int dim_at_compile_time = static_cast<int>(N);
  static std::size_t size(const F& f) { return f.size(); }
  static std::size_t dim(const F&) { return N; }
  static const float* row(const F& f, std::size_t i) { return f[i].data(); }
};

}  // namespace c2f::traits
