// Built by the tests against an installed copy of c2f (find_package(c2f CONFIG)), and against the build
// folder's export. It includes the headers it uses rather than the umbrella c2f/c2f.hpp, whose recognition
// pipeline takes far longer to compile (examples/01_minimal.cpp and the tests include the umbrella).
#include <c2f/recognition/voting.hpp>
#include <c2f/search/brute_force_index.hpp>
#include <c2f/search/feature_database.hpp>
#include <c2f/search/lnbnn.hpp>
#include <cstdio>
#include <string>

#ifdef CONSUMER_WITH_HNSWLIB
bool hnswlib_part_works();
#endif
#ifdef CONSUMER_WITH_FAISS
bool faiss_part_works();
#endif
#ifdef CONSUMER_WITH_BOP
bool bop_part_works();
#endif
#ifdef CONSUMER_WITH_OPENCV
bool opencv_part_works();
#endif

// Reports a component's part, true when it works.
bool component_works(const char* name, bool works) {
  std::printf("consumer: the %s component %s\n", name, works ? "works" : "FAILS");
  return works;
}

int main() {
  c2f::FeatureDatabaseBuilder builder;
  for (int o = 0; o < 3; ++o) {
    const std::size_t id = builder.add_object("object_" + std::to_string(o));
    Eigen::Matrix3Xf keypoints = Eigen::Matrix3Xf::Random(3, 20);
    c2f::DescriptorMatrix descriptors = c2f::DescriptorMatrix::Constant(20, 8, float(o));
    descriptors += 0.01f * c2f::DescriptorMatrix::Random(20, 8);
    builder.add_surface(id, keypoints, descriptors);
  }
  const auto db = builder.build<c2f::BruteForceIndex>();
  const c2f::DescriptorMatrix segment = c2f::DescriptorMatrix::Constant(5, 8, 2.f);
  const auto best = c2f::vote(c2f::lnbnn(db, segment));
  std::printf("consumer: best object %s\n", db.object_name(best.front().object).c_str());
#ifdef CONSUMER_WITH_HNSWLIB
  if (!component_works("hnswlib", hnswlib_part_works())) return 1;
#endif
#ifdef CONSUMER_WITH_FAISS
  if (!component_works("faiss", faiss_part_works())) return 1;
#endif
#ifdef CONSUMER_WITH_BOP
  if (!component_works("bop", bop_part_works())) return 1;
#endif
#ifdef CONSUMER_WITH_OPENCV
  if (!component_works("opencv", opencv_part_works())) return 1;
#endif
  return best.front().object == 2 ? 0 : 1;
}
