// The bop component from an installed c2f: a results CSV written and read back.
#include <c2f/bop/dataset.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>

bool bop_part_works() {
  const std::string csv = (std::filesystem::temp_directory_path() / "c2f_consumer_results.csv").string();
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 3) = 0.25;
  c2f::bop::write_results_csv(csv, {{1, 3, 5, 0.75, T, 0.5}});
  const std::vector<c2f::bop::Result> back = c2f::bop::read_results_csv(csv);
  std::remove(csv.c_str());
  return back.size() == 1 && back[0].obj_id == 5 && c2f::bop::object_name(back[0].obj_id) == "obj_000005" &&
         std::abs(back[0].T_scene_model(0, 3) - 0.25) < 1e-9;
}
