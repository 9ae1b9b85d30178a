// 01_minimal: the coarse stage in ~30 lines. Train a database from feature models (here synthetic
// SHOT-like descriptors), then ask which object a segment's descriptors come from.
#include <c2f/c2f.hpp>
#include <cstdio>

#include "common/synthetic_features.hpp"

int main() {
  c2f::examples::SyntheticFeatureParams params;
  params.num_objects = 5;
  const c2f::examples::SyntheticFeatureWorld world(params);

  // Training: one surface per view, each with keypoints (+normals) and descriptors.
  c2f::FeatureDatabaseBuilder builder;
  c2f::examples::add_to_builder(world, builder);
  const auto db = builder.build<c2f::BruteForceIndex>();  // ONE index over every surface

  // Recognition: a segment of object 3 seen from a new angle, with 20% clutter descriptors.
  const c2f::DescriptorMatrix segment = world.query(3, 1.0, 300, 0.25f, 0.2f, /*seed=*/7);
  const c2f::LnbnnResult surfaces = c2f::lnbnn(db, segment);  // Algorithm 1, top t surfaces
  const std::vector<c2f::ObjectCandidate> objects = c2f::vote(surfaces);

  for (const auto& c : objects)
    std::printf("%-10s votes=%zu score=%.3f\n", db.object_name(c.object).c_str(), c.votes, c.score);
  return objects.empty() || objects.front().object != 3;  // exit 0 when object_3 wins
}
