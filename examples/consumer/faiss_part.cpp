// The faiss component from an installed c2f: an exact FAISS index finds each row itself.
#include <c2f/faiss/faiss_index.hpp>

bool faiss_part_works() {
  const c2f::DescriptorMatrix rows = c2f::DescriptorMatrix::Random(300, 16);
  c2f::FaissParams p;
  p.factory = "Flat";
  const c2f::FaissIndex index(c2f::make_view(rows), p);
  for (Eigen::Index r = 0; r < rows.rows(); ++r) {
    std::size_t i = 0;
    float d = 0;
    if (index.knn_search(rows.row(r).data(), 1, &i, &d) != 1 || i != std::size_t(r)) return false;
  }
  return true;
}
