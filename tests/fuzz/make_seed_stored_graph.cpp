// Writes tests/fuzz/seeds/database/seed_v5.c2f: a two-object database of the current format with its stored graph
// (M = 4), PPF tables and revolution axes, a seed from which the database fuzzer reaches the row blocks, the stored
// structures and GraphIndex::load. (seed_stored_graph.c2f beside it was written by this program before format 5, with
// every dense point at the origin: it keeps the format 4 reader fuzzed.) Not built by CMake; from the source folder:
//   g++ -std=c++17 -I include -I adapters/hnswlib/include -I /usr/include/eigen3 tests/fuzz/make_seed_stored_graph.cpp
//   \
//       -o /tmp/make_seed -pthread && /tmp/make_seed tests/fuzz/seeds/database/seed_v5.c2f
#include <cmath>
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
    obj.dense.points.resize(3, 12);  // a small ring (radius 2 cm, two rows): a PPF table and an axis to look for
    obj.dense.normals.resize(3, 12);
    for (int i = 0; i < 12; ++i) {
      const float a = 6.2831853f * float(i % 6) / 6.0f;
      obj.dense.points.col(i) = Eigen::Vector3f(0.02f * std::cos(a), 0.02f * std::sin(a), 0.01f * float(i / 6));
      obj.dense.normals.col(i) = Eigen::Vector3f(std::cos(a), std::sin(a), 0.0f);
    }
    m.objects.push_back(obj);
  }
  std::vector<c2f::IndexedCloud<c2f::KdTreeIndex>> clouds;
  for (const auto& o : m.objects) clouds.emplace_back(o.dense.points, o.dense.normals);
  c2f::PpfParams pp;
  pp.sampling_ratio = 0.2;  // a few points, a small table
  m.structures = c2f::make_model_structures(clouds, c2f::model_diameters(clouds), true, pp, c2f::RevolutionParams{}, 1);
  c2f::HnswParams p;
  p.M = 4;  // a small seed: 9 links per node on the base layer
  c2f::store_graphs(m, p);
  c2f::save_trained_models(argv[1], m);
}
