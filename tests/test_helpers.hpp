#pragma once
// Helpers shared by the tests: random data and a naive reference k-NN written independently of
// the library's indices.
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "c2f/core/types.hpp"

namespace c2f::test {

// Under AddressSanitizer (5-10x slower) the longest tests run on less data, to keep CI within its
// time; the code they run is the same.
#if defined(__SANITIZE_ADDRESS__)  // GCC
constexpr bool kSanitized = true;
#elif defined(__has_feature)  // clang
constexpr bool kSanitized = __has_feature(address_sanitizer);
#else
constexpr bool kSanitized = false;
#endif

/// A file name in this test process's own scratch folder (the system's temporary folder, c2f_tests_PID), which is
/// removed with what is in it when the process ends.
inline std::filesystem::path scratch(const std::string& name) {
  struct Folder {
    std::filesystem::path path;
    ~Folder() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  };
  static const Folder folder{std::filesystem::temp_directory_path() / ("c2f_tests_" + std::to_string(::getpid()))};
  std::filesystem::create_directories(folder.path);
  return folder.path / name;
}

/// A cloud of points and their normals, given as vectors.
inline PointNormalCloud cloud_of(const std::vector<Eigen::Vector3f>& p, const std::vector<Eigen::Vector3f>& n) {
  PointNormalCloud c;
  c.points.resize(3, Eigen::Index(p.size()));
  c.normals.resize(3, Eigen::Index(p.size()));
  for (std::size_t i = 0; i < p.size(); ++i)
    c.points.col(Eigen::Index(i)) = p[i], c.normals.col(Eigen::Index(i)) = n[i];
  return c;
}

inline DescriptorMatrix random_rows(std::size_t n, std::size_t d, std::uint64_t seed) {
  std::mt19937 rng{std::uint32_t(seed)};
  std::uniform_real_distribution<float> u(0.f, 1.f);
  DescriptorMatrix m{Eigen::Index(n), Eigen::Index(d)};
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

/// Rows drawn around `clusters` centres with spread `sigma`.
inline DescriptorMatrix clustered_rows(std::size_t n, std::size_t d, std::size_t clusters, float sigma,
                                       std::uint64_t seed) {
  std::mt19937 rng{std::uint32_t(seed)};
  std::normal_distribution<float> g(0.f, 1.f);
  const DescriptorMatrix centres = random_rows(clusters, d, seed + 99);
  std::uniform_int_distribution<std::size_t> pick(0, clusters - 1);
  DescriptorMatrix m{Eigen::Index(n), Eigen::Index(d)};
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    const auto c = Eigen::Index(pick(rng));
    for (Eigen::Index j = 0; j < m.cols(); ++j) m(i, j) = centres(c, j) + sigma * g(rng);
  }
  return m;
}

/// Naive k-NN: every distance in double, sorted by (distance, index).
inline std::vector<std::pair<double, std::size_t>> naive_knn(const DescriptorMatrix& data, const float* q,
                                                             std::size_t k) {
  std::vector<std::pair<double, std::size_t>> all;
  for (Eigen::Index i = 0; i < data.rows(); ++i) {
    double s = 0;
    for (Eigen::Index j = 0; j < data.cols(); ++j) {
      const double diff = double(data(i, j)) - double(q[j]);
      s += diff * diff;
    }
    all.emplace_back(s, std::size_t(i));
  }
  std::sort(all.begin(), all.end());
  all.resize(std::min(k, all.size()));
  return all;
}

}  // namespace c2f::test
