// The hnswlib component from an installed c2f: a graph over random rows finds each row itself.
#include <c2f/hnswlib/hnsw_index.hpp>

bool hnswlib_part_works() {
  const c2f::DescriptorMatrix rows = c2f::DescriptorMatrix::Random(500, 16);
  const c2f::HnswIndex index(c2f::make_view(rows));
  std::size_t hits = 0;
  for (Eigen::Index r = 0; r < rows.rows(); ++r) {
    std::size_t i = 0;
    float d = 0;
    hits += index.knn_search(rows.row(r).data(), 1, &i, &d) == 1 && i == std::size_t(r);
  }
  return hits >= 490;
}
