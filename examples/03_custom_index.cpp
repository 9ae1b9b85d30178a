// 03_custom_index: bring your own descriptor container and nearest-neighbour index.
// Neither type knows c2f; two traits specialisations make them usable by every stage.
#include <c2f/c2f.hpp>
#include <cstdio>
#include <vector>

#include "common/synthetic_features.hpp"

namespace my {
/// A descriptor store of your own: 128-float rows in one std::vector.
struct Descriptors {
  std::vector<float> values;
  std::size_t count() const { return values.size() / 128; }
};
/// An index of your own (a plain scan here; yours may be a GPU or a remote service).
struct ScanIndex {
  std::vector<float> rows;
  std::size_t dim;
};
}  // namespace my

template <>
struct c2f::traits::feature_traits<my::Descriptors> {
  static constexpr int dim_at_compile_time = 128;
  static std::size_t size(const my::Descriptors& d) { return d.count(); }
  static std::size_t dim(const my::Descriptors&) { return 128; }
  static const float* row(const my::Descriptors& d, std::size_t i) { return d.values.data() + i * 128; }
};

template <>
struct c2f::traits::index_traits<my::ScanIndex> {
  static std::size_t size(const my::ScanIndex& s) { return s.rows.size() / s.dim; }
  static std::size_t dim(const my::ScanIndex& s) { return s.dim; }
  static std::size_t knn_search(const my::ScanIndex& s, const float* q, std::size_t k, std::size_t* idx, float* sq) {
    std::vector<std::pair<float, std::size_t>> all;
    for (std::size_t i = 0; i < size(s); ++i) {
      float d = 0;
      for (std::size_t j = 0; j < s.dim; ++j) d += (s.rows[i * s.dim + j] - q[j]) * (s.rows[i * s.dim + j] - q[j]);
      all.emplace_back(d, i);
    }
    const std::size_t n = std::min(k, all.size());
    std::partial_sort(all.begin(), all.begin() + std::ptrdiff_t(n), all.end());
    for (std::size_t i = 0; i < n; ++i) std::tie(sq[i], idx[i]) = all[i];
    return n;
  }
};

int main() {
  c2f::examples::SyntheticFeatureParams params;
  params.num_objects = 4;
  params.dim = 128;
  params.surfaces_per_object = 8;
  const c2f::examples::SyntheticFeatureWorld world(params);
  c2f::FeatureDatabaseBuilder builder;
  c2f::examples::add_to_builder(world, builder);
  const auto db = builder.build([](c2f::DescriptorView all) {
    return my::ScanIndex{std::vector<float>(all.data(), all.data() + all.size()), std::size_t(all.cols())};
  });
  const c2f::DescriptorMatrix q = world.query(2, 0.5, 100, 0.25f, 0.1f, 3);
  my::Descriptors segment{std::vector<float>(q.data(), q.data() + q.size())};
  const auto objects = c2f::vote(c2f::lnbnn(db, segment));
  std::printf("best: %s (%zu votes)\n", db.object_name(objects.front().object).c_str(), objects.front().votes);
  return objects.front().object != 2;
}
