// 05_custom_stage: replace one stage of the Recognizer and keep the others. Here the pose stage (Umeyama inside
// RANSAC) becomes Umeyama on every pair of the correspondence group, and a validator of one's own (the robot's
// workspace) joins the chain after the built-in ones. Synthetic scene with exact ground truth.
#include <c2f/c2f.hpp>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "common/synthetic_scene.hpp"

int main() {
  const c2f::examples::SyntheticSceneWorld world;  // 3 objects, 50% clutter, 40% occlusion
  c2f::FeatureDatabaseBuilder builder;
  world.train(builder);
  c2f::Recognizer<c2f::BruteForceIndex> recognizer(builder.build<c2f::BruteForceIndex>(), world.dense_models());

  auto stages = recognizer.stages();  // the built-in stages, made from recognizer.params()
  // The geometric-consistency groups are nearly free of outliers: fit all of a group at once.
  stages.pose = [](const Eigen::Matrix3Xf& model, const Eigen::Matrix3Xf& scene, const c2f::StageContext&) {
    const c2f::UmeyamaResult u = c2f::umeyama(model, scene);
    c2f::RansacResult r;
    r.converged = u.valid;
    r.T_target_source = u.T_target_source;
    for (std::size_t k = 0; u.valid && k < std::size_t(model.cols()); ++k) r.inliers.push_back(k);
    r.num_inliers = r.inliers.size();
    return r;
  };
  // Only what the arm reaches: 0.3 to 1.5 m in front of the camera.
  stages.validators.push_back(
      {"workspace", c2f::Stage::validator, [](c2f::Detection& d, const auto&, std::string& why) {
         const float z = d.T_scene_model(2, 3);
         if (z >= 0.3f && z <= 1.5f) return true;
         why = "z " + std::to_string(z) + " m is out of reach";
         return false;
       }});
  recognizer.set_stages(std::move(stages));

  const c2f::examples::SyntheticScene scene = world.scene({0, 1, 2}, /*seed=*/3);
  std::vector<bool> found(3, false);
  for (const c2f::Detection& d : recognizer.recognize(scene.segments)) {
    const c2f::PoseError e = c2f::pose_error(d.T_scene_model, scene.T_scene_model[d.object]);
    std::printf("%-10s score %.3f, %zu of %zu pairs, error %.2f mm %.2f deg\n", d.name.c_str(), d.score,
                d.stats.ransac_inliers, d.stats.group_size, 1000 * e.translation, e.rotation * 180 / M_PI);
    if (e.translation < 0.005 && e.rotation < 2.0 * M_PI / 180) found.at(d.object) = true;
  }
  return found == std::vector<bool>(3, true) ? 0 : 1;  // exit 0: the three objects within 5 mm and 2 degrees
}
