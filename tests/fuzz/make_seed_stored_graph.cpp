// Writes tests/fuzz/seeds/database/seed_stored_graph.c2f: a two-object database with its stored graph (M = 4),
// a seed from which the database fuzzer reaches GraphIndex::load. Not built by CMake; from the source folder:
//   g++ -std=c++17 -I include -I adapters/hnswlib/include -I /usr/include/eigen3 tests/fuzz/make_seed_stored_graph.cpp
//   \
//       -o /tmp/make_seed -pthread && /tmp/make_seed tests/fuzz/seeds/database/seed_stored_graph.c2f
#include <random>
#include "c2f/hnswlib/store_graphs.hpp"
int main(int, char** argv) {
  c2f::TrainedModels m;
  m.metadata = R"({"descriptor":"seed"})";
  std::mt19937 rng(5);
  std::normal_distribution<float> g(0.f, 1.f);
  for (int o = 0; o < 2; ++o) {
    c2f::TrainedObject obj;
    obj.name = "object_" + std::to_string(o);
    for (int s = 0; s < 2; ++s) {
      c2f::TrainedSurface ts;
      const int n = 10 + s;
      ts.keypoints.points.resize(3, n);
      ts.keypoints.normals.resize(3, n);
      ts.descriptors.resize(n, 8);
      for (int i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k) ts.keypoints.points(k, i) = 0.01f * g(rng);
        ts.keypoints.normals.col(i) = Eigen::Vector3f(0, 0, 1);
        for (int k = 0; k < 8; ++k) ts.descriptors(i, k) = float(o) + 0.1f * g(rng);
      }
      ts.view = s;
      obj.surfaces.push_back(ts);
    }
    obj.dense.points = Eigen::Matrix3Xf::Zero(3, 4);
    obj.dense.normals = Eigen::Matrix3Xf::Zero(3, 4);
    obj.dense.normals.row(2).setOnes();
    m.objects.push_back(obj);
  }
  c2f::HnswParams p;
  p.M = 4;  // a small seed: 9 links per node on the base layer
  c2f::store_graphs(m, p);
  c2f::save_trained_models(argv[1], m);
}
