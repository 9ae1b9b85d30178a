#pragma once
/// @file
/// `c2f evaluate`: detections against ground truth, as Table 1 and Fig. 4 of the paper. A detection is
/// a true positive when it names the object of a ground-truth instance of its scene and its pose is
/// within the translation and rotation thresholds, up to the object's symmetry (a can turned about its
/// axis is the same can); each instance is matched once (detections in descending score, each to its
/// closest free instance). Recall = TP / (TP + FN), precision = TP / (TP + FP).
/// Instances seen less than `min_visible` are "don't care": a detection of one counts neither way.

#include <Eigen/Core>
#include <array>
#include <limits>
#include <string>
#include <vector>

namespace c2f::eval {

struct GtObject {
  std::string object;
  Eigen::Matrix4d T_scene_model = Eigen::Matrix4d::Identity();
  double visible_fraction = 1;
  int symmetry_order = 0;  ///< 0 none, -1 continuous about the model's z axis through symmetry_centre, n n-fold
  Eigen::Vector3d symmetry_centre = Eigen::Vector3d::Zero();
  std::string mesh;         ///< the model's mesh (absolute, or empty): for ADD / ADD-S
  double mesh_scale = 1.0;  ///< metres per unit of the mesh file (BOP's models: 1e-3)
  /// symmetry transformations T_model_model [m] besides the identity (BOP's models_info.json, continuous ones
  /// discretised): where given, they replace symmetry_order
  std::vector<Eigen::Matrix4d> symmetries;
  double diameter = 0.0;  ///< [m], 0 when unknown (BOP: models_info.json)
  int obj_id = -1;        ///< BOP object id, -1 outside BOP
};
struct GtScene {
  std::string scene;  ///< the scene file's stem (BOP: SSSSSS_IIIIII)
  std::vector<GtObject> objects;
  bool has_camera = false;                          ///< BOP: K and width are known (for MSPD)
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  ///< intrinsics [px]
  int width = 640;                                  ///< image width [px]
};
struct DetObject {
  std::string object;
  Eigen::Matrix4d T_scene_model = Eigen::Matrix4d::Identity();
  double score = 0;
  double time = -1;  ///< BOP results: seconds for the image, -1 when unknown
};
struct DetScene {
  std::string scene;
  std::vector<DetObject> detections;
};

/// @throws c2f::invalid_argument on a missing or malformed file (naming the file and the field)
GtScene load_ground_truth(const std::string& file);
DetScene load_detections(const std::string& file);
/// A file or every *.json of a folder, sorted.
std::vector<std::string> json_files(const std::string& path, const char* option);

/// True when `path` is a BOP scene folder or a folder of them (BOP/test).
bool is_bop_scenes(const std::string& path);
/// The ground truth of BOP scenes (scene_gt.json, scene_camera.json per scene), one GtScene per image named
/// SSSSSS_IIIIII, objects obj_NNNNNN with their models (`models_dir`, default: ../../models of the scenes),
/// diameters and symmetries. @throws c2f::invalid_argument on missing or malformed files
std::vector<GtScene> load_bop_ground_truth(const std::string& scenes, std::string models_dir = {});
/// A BOP results CSV as detections, one DetScene per image named SSSSSS_IIIIII.
std::vector<DetScene> load_bop_results(const std::string& csv);

/// The BOP recalls (bop_toolkit's definitions, see c2f/bop/metrics.hpp). VSD is not computed: `ar` is the
/// mean of the MSSD and MSPD recalls.
struct BopScores {
  double ar_mssd = 0, ar_mspd = 0, ar = 0;
  double add_recall = 0;  ///< ADD (ADI = ADD-S for objects with symmetries) below 0.1 of the diameter
  std::size_t instances = 0, estimates = 0;
  double mean_time = 0;  ///< seconds per image, from the results' time column (-1 rows excluded)
};
BopScores bop_scores(const std::vector<GtScene>& truth, const std::vector<DetScene>& detections);
std::string bop_report_text(const BopScores& s);

struct EvalParams {
  double max_translation = 0.05;   ///< [m]
  double max_rotation_deg = 10.0;  ///< [deg]
  double min_visible = 0.0;        ///< instances seen less are "don't care"
  bool symmetry = true;            ///< reduce errors by the ground truth's symmetries
};

/// The error of one detection against one instance.
struct PoseErrors {
  double translation = 0;                                      ///< [m]
  double rotation_deg = 0;                                     ///< [deg]
  Eigen::Vector3d translation_axes = Eigen::Vector3d::Zero();  ///< |error| along camera x, y, z [m]
  Eigen::Vector3d rotation_axes = Eigen::Vector3d::Zero();     ///< |rotation vector| about camera x, y, z [deg]
  double add = std::numeric_limits<double>::quiet_NaN();       ///< mean model point distance [m] (mesh known)
  double adds = std::numeric_limits<double>::quiet_NaN();      ///< ADD-S: to the closest model point [m]
};
/// Errors of T_det against T_gt, with the ground truth turned by the instance's symmetry that fits best.
PoseErrors pose_errors(const Eigen::Matrix4d& T_det, const GtObject& gt, bool use_symmetry = true);

struct Match {
  std::string scene, object;
  PoseErrors errors;
  double score = 0;
};
struct EvalResult {
  std::size_t scenes = 0, tp = 0, fp = 0, fn = 0, ignored = 0;
  double recall = 0, precision = 0, f1 = 0;
  std::vector<Match> matches;                ///< the true positives
  std::vector<std::string> false_positives;  ///< "scene: object (why)"
  std::vector<std::string> false_negatives;
  std::vector<std::string> unmatched_scenes;  ///< ground truth without detections file, or the reverse
  double mean(double PoseErrors::*field) const;
  double median(double PoseErrors::*field) const;
  std::array<std::vector<double>, 3> translation_axes_mm() const;
  std::array<std::vector<double>, 3> rotation_axes_deg() const;
};

/// Pairs scenes by name; a ground-truth scene without detections counts all its instances as misses.
EvalResult evaluate(const std::vector<GtScene>& truth, const std::vector<DetScene>& detections,
                    const EvalParams& params = {});

/// Table 1 and the error summary as text.
std::string report_text(const EvalResult& r, const EvalParams& params);
/// Everything as JSON (the same figures, plus every match and miss).
std::string report_json(const EvalResult& r, const EvalParams& params);

}  // namespace c2f::eval
