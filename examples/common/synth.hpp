#pragma once
/// @file
/// `c2f synth`: a Willow-like data set rendered from meshes with exact ground truth. Per object 37
/// training views on a turntable; test scenes of several objects on a table with distractors and
/// occlusion, each seen from several viewpoints, with a ground-truth JSON per scene view
/// (../shared/data/README.md format, plus the visible fraction and the symmetry of each object).
///
/// Output layout:
///   OUT/models/NAME/view_XX.pcd   organized XYZRGBA cloud of the object alone (cropped to its pixels)
///   OUT/models/NAME/view_XX.txt   T_view_model (4 rows of 4 numbers, model -> view camera)
///   OUT/models/NAME.ply           instead of the views with point_models: the bare points, mm
///   OUT/meshes/NAME.ply           the true shape, in the model frame of the ground truth
///   OUT/scenes/scene_SSS_V.pcd    organized 640x480 XYZRGBA + label (0 table/none, 10 + i the i-th
///                                 ground-truth object, 100 + j the j-th distractor)
///   OUT/scenes/scene_SSS_V.json   ground truth
///   OUT/dataset.json              the parameters it was made with
/// Everything is a function of the parameters and the seed: the same seed writes the same bytes.

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "mesh.hpp"
#include "render.hpp"

namespace c2f::synth {

struct SynthParams {
  std::string meshes_dir;           ///< empty: the project's generated objects
  std::size_t objects = 0;          ///< 0: all
  std::size_t scenes = 14;          ///< scene layouts
  std::size_t views_per_scene = 4;  ///< viewpoints per layout
  std::size_t training_views = 37;
  std::size_t min_per_scene = 3, max_per_scene = 6;  ///< database objects per scene
  std::size_t max_distractors = 2;                   ///< 1..max distractors (shapes in no database)
  /// Pieces of clutter besides the distractors (smaller shapes in no database, radius 1.2-2.5 cm, 1.5 cm apart; as
  /// many as fit): 50 give scenes of 50+ segments.
  std::size_t clutter = 0;
  double min_visible = 0.35;        ///< layouts are redrawn until every object shows this share in every view
  float training_distance = 0.75f;  ///< turntable camera distance [m]
  /// Smallest gap between the footprint circles of two objects on the table [m]; 0 puts them side by side,
  /// touching where their outlines are round (a pile of touching objects, segments that hold two of them).
  float gap = 0.02f;
  /// Models as a user of a BOP-like data set has them, instead of turntable views: OUT/models/NAME.ply with
  /// only the points of the surface (`point_model_points` of them, no faces, no colour, millimetres), in a
  /// frame whose origin lies 0.3-0.6 m from the points; meshes/ and the ground truth use the same frame.
  bool point_models = false;
  std::size_t point_model_points = 2621;
  /// Scenes as a laser scanner records them instead of depth-camera frames: `laser_factor` times the camera's
  /// resolution (4: 0.4-0.5 mm apart at the scenes' 0.85-1.1 m), laser_sensor()'s noise, no colour,
  /// unorganized (the finite points only), cropped to the objects' part of the image.
  bool laser = false;
  int laser_factor = 4;
  std::uint64_t seed = 1;
  Camera camera;
  SensorModel sensor;
};

using Log = std::function<void(const std::string&)>;

/// Symmetry of a shape about the vertical axis through `centre` (model frame), found by rotating samples
/// of its surface: order 0 = none, -1 = continuous, n = n-fold (2 or 4).
struct Symmetry {
  int order = 0;
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();
};
/// Tests rotations by 180, 90 and a few odd angles: symmetric when the mean distance of the rotated
/// samples to the surface is below `tolerance` [m].
Symmetry detect_symmetry(const Mesh& mesh, float tolerance = 0.0015f);

/// The objects of a data set: the generated ones, or the meshes of params.meshes_dir.
std::vector<Mesh> dataset_objects(const SynthParams& params);

/// Renders and writes the whole data set. @throws c2f::invalid_argument on bad parameters or I/O errors
void write_dataset(const std::string& out_dir, const SynthParams& params, const Log& log = {});

/// LZF compression (liblzf's format, what PCL's binary_compressed PCDs hold).
std::string lzf_compress(const std::string& data);

/// Writes an organized binary_compressed PCD (x y z rgba, and label when `labels` is not empty);
/// `crop` = {u0, v0, u1, v1} inclusive (all of it when empty). `scan`: a laser scan's file instead, unorganized
/// (the finite points only, row by row) and without colour.
void write_pcd(const std::string& file, const RenderBuffers& b, const Camera& cam,
               const std::vector<std::uint32_t>& labels = {}, const std::vector<int>& crop = {}, bool scan = false);

/// A pose file: 4 lines of 4 numbers, row-major.
void write_pose(const std::string& file, const Eigen::Matrix4f& T);

}  // namespace c2f::synth
