#pragma once
/// @file
/// The workflow of the `c2f` tool on PCL clouds, as a library: models from files, folders of views and BOP
/// models folders -> TrainedModels (train); a database or trained models -> SceneRecognizer; a scene file or a
/// BOP image -> Scene -> SceneResult (detections, segments, per-stage timings, warnings).
///
/// Header-only by default: this header includes its definitions (c2f/pcl/impl/workflow.hpp, which parses PCL's
/// headers). A program with several translation units that use the workflow can compile the definitions once:
/// define C2F_SEPARATE_COMPILATION for every translation unit of the program, and include
/// c2f/pcl/impl/workflow.hpp in exactly one of them; the others then see declarations only (no PCL headers).
/// Link c2f::pcl (and c2f::opencv for SIFT and BOP images: SceneRecognizer and train use them where that target
/// is linked, see have_sift()).
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "c2f/io/database_file.hpp"
#include "c2f/pipeline/recognizer.hpp"
#include "c2f/search/any_index.hpp"

namespace c2f::workflow {

/// Feature settings shared by training and recognition (stored in the database's metadata).
struct FeatureSettings {
  /// The radii follow the models' size unless given (> 0): SHOT's support is a quarter of the models' median
  /// diameter (within 1-10 cm), keypoints are a quarter of that apart (resolve_scale). Stored resolved.
  float model_keypoint_radius = 0.0f;  ///< [m], 0: shot_radius / 4
  float scene_keypoint_radius = 0.0f;  ///< [m], 0: shot_radius / 4
  float shot_radius = 0.0f;            ///< [m], 0: a quarter of the models' median diameter
  bool color = false;                  ///< SHOT-colour
  /// also SIFT on the colour image, back-projected to 3D (organized views and scenes only; needs the
  /// OpenCV adapter): a second descriptor type beside SHOT (Recognizer::add_descriptor_type)
  bool sift = false;
  /// Model files that are complete 3D models (a point model or a mesh's vertices: unorganized and facing
  /// every direction, see surface_coverage) are trained as views rendered from a sphere of viewpoints:
  /// -1 (auto) renders such models with ModelViewParams' default number of views and trains any other file
  /// as one recorded view; 0 trains every file as it is; N > 0 renders every unorganized model file from N
  /// viewpoints.
  int model_views = -1;
  /// The trained views' mean point spacing [m], measured by train() (0: unknown). An unorganized scene far denser
  /// than that (a laser scan) is thinned to it before its normals (SceneRecognizer::recognize).
  float model_spacing = 0.0f;
  /// Threads (0: all cores) of training and of a scene's features; not stored (SceneRecognizer takes
  /// RecognizerParams::num_threads). Results do not depend on it.
  int threads = 0;
  std::string to_json() const;
  static FeatureSettings from_json(const std::string& text);  ///< throws c2f::invalid_argument
};

/// Receives progress lines (training: one per model; recognition: one per stage). Empty: silent.
using Log = std::function<void(const std::string&)>;
/// Builds the merged descriptor index of a database from its rows (the view outlives the index). Empty: the
/// database's own choice: the graph it stores for that descriptor type (c2f::GraphIndex, see
/// c2f/hnswlib/store_graphs.hpp), else the exact BruteForceIndex on FeatureSettings::threads threads.
/// c2f::HnswIndex (c2f/hnswlib/hnsw_index.hpp) builds a graph in the process instead:
/// `[](DescriptorView v) { return AnyIndex(HnswIndex(v), "hnsw"); }`.
using IndexFactory = std::function<AnyIndex(DescriptorView)>;

/// The settings with their zero radii resolved from the models' diameters [m] (see FeatureSettings); logged.
/// @throws c2f::invalid_argument on a negative or non-finite radius, or no diameter to derive them from
FeatureSettings resolve_scale(FeatureSettings settings, const std::vector<double>& diameters, const Log& log = {});

/// True when this build has the OpenCV adapter (FeatureSettings::sift and BOP images need it).
bool have_sift();
/// The image ids of a BOP scene folder that have a depth image. @throws c2f::invalid_argument, or without OpenCV
std::vector<int> bop_image_ids(const std::string& scene_dir);

/// One view of a model: a cloud and its pose T_view_model (model -> view camera; identity for a model
/// cloud already in its own frame).
struct ModelView {
  std::string file;
  Eigen::Matrix4f T_view_model = Eigen::Matrix4f::Identity();
  /// >= 0: the view is the points of `file` with this `label` (a model PCD of `c2f build-model`, already in
  /// the model frame); their normals are re-estimated and turned the way the file's own normals face
  std::int64_t label = -1;
};
/// A model to train: a name and its views (one trained surface each).
struct ModelSource {
  std::string name;
  std::vector<ModelView> views;
  /// metres per unit of the files: 1 (metres), 1e-3 (millimetres, as BOP's models), or 0: millimetres when
  /// a model file spans more than 10 units (no object to grasp is 10 m long), else metres
  double scale = 0.0;
  int bop_id = -1;  ///< the object id of a BOP models folder (obj_NNNNNN.ply), else -1
};
/// The models of a path: a model file (NAME.pcd / NAME.ply), or a folder of them and of `NAME/`
/// folders of views `*.pcd` each with its pose `*.txt` (as `c2f synth` writes them), sorted by name.
/// A BOP models folder (with models_info.json) gives its obj_NNNNNN.ply files, in millimetres.
/// A PCD with a `label` field of several values (`c2f build-model`) gives one view per label.
/// @throws c2f::invalid_argument on a missing path, no model, a view without its pose or a bad pose
std::vector<ModelSource> model_sources(const std::string& path, const char* option = "--models");
/// Reads a pose file: 4 lines of 4 numbers, a rigid transform. @throws c2f::invalid_argument otherwise
Eigen::Matrix4f read_pose(const std::string& file);

/// Trains one object per source, one surface per view (keypoints and normals brought into the model
/// frame); the dense model is the union of the views, thinned to the dense spacing. A view too small
/// for a descriptor is skipped with a log line; a model left without surfaces is an error.
/// @throws c2f::invalid_argument on unreadable files, empty clouds, or models too small for a descriptor
TrainedModels train(const std::vector<ModelSource>& models, const FeatureSettings& settings, const Log& log = {});
/// Trains from model files (NAME.pcd / NAME.ply): one surface each.
TrainedModels train(const std::vector<std::string>& model_files, const FeatureSettings& settings, const Log& log = {});

/// The PCL cloud of a Scene (defined in c2f/pcl/scene_cloud.hpp, which code that works on it with PCL includes).
struct SceneCloud;

/// A scene cloud read once, shared by recognition, segmentation and the files drawn from it.
class Scene {
 public:
  /// @param scale metres per unit of the file: 1 (metres), 1e-3 (millimetres), or 0 (auto): millimetres when the
  ///        median distance of its points from the sensor exceeds 20 units (no depth camera sees 20 m)
  /// @throws c2f::invalid_argument on a missing or unreadable file, no points, no x, y, z, or a scale < 0
  static Scene load(const std::string& file, double scale = 0.0);
  /// Metres per unit the file was read with (1 unless it was in millimetres).
  double scale() const { return scale_; }
  /// Image `im_id` of a BOP scene folder (depth/, rgb/, scene_camera.json) as an organized coloured cloud
  /// in metres, named SCENE/IMAGE. @throws c2f::invalid_argument on missing or bad files, or without OpenCV
  static Scene load_bop(const std::string& scene_dir, int im_id);
  const std::string& file() const { return file_; }
  unsigned width() const;
  unsigned height() const;
  std::size_t size() const;
  double load_ms() const { return load_ms_; }
  /// The file's `label` field, one per point (ground truth of the segmentation data sets); empty without one.
  const std::vector<std::uint32_t>& labels() const { return labels_; }

  using Cloud = SceneCloud;
  const Cloud& cloud() const { return *cloud_; }

 private:
  std::string file_;
  std::shared_ptr<const Cloud> cloud_;
  std::vector<std::uint32_t> labels_;
  double load_ms_ = 0;
  double scale_ = 1.0;
};

/// An unorganized scene far denser than `spacing` [m] (a laser scan; the trained views' FeatureSettings::model_spacing)
/// thinned to it: the points uniform_sample() keeps at that cube edge, indices into the scene. Empty (not thinned)
/// where the scene is organized, has fewer than 1000 points, or keeps more than half of them; or spacing <= 0.
std::vector<std::size_t> thinned_points(const Scene& scene, float spacing);

/// The depth image of an organized scene with its fitted pinhole intrinsics (DepthImage::from_organized);
/// empty for an unorganized scene or one whose points fix no pinhole (too few, or not in a camera frame), with
/// `why` (when given) set to the reason.
DepthImage depth_image(const Scene& scene, std::string* why = nullptr);

/// Per-stage timings of SceneRecognizer::recognize [ms].
struct SceneTimings {
  double load = 0, thinning = 0, normals = 0, keypoints = 0, shot = 0, sift = 0, segmentation = 0, coarse = 0, fine = 0,
         segmentation_plane = 0, segmentation_supervoxels = 0, segmentation_merge = 0,  ///< parts of segmentation
      recognition = 0,
         total = 0;  ///< coarse / fine: summed over the segments that gave detections; recognition: all of it
};

struct SceneResult {
  std::vector<Detection> detections;
  /// segmentation, one per scene point (of the thinned scene where it was thinned: one per `kept` point)
  std::vector<std::uint32_t> labels;
  std::vector<std::size_t> kept;  ///< a thinned scene's points (indices into the scene); empty: not thinned
  /// The plane the objects stand on (n, d: n . p + d > 0 above it, n towards the camera; scene frame), as the
  /// segmentation found it; zero without one
  Eigen::Vector4f support_plane = Eigen::Vector4f::Zero();
  std::size_t num_segments = 0, num_keypoints = 0, dropped_descriptors = 0, num_sift_keypoints = 0;
  SceneTimings timings;
  /// What the user should know about this scene's result (a check that could not run, and why).
  std::vector<std::string> warnings;
};

/// The Recognizer's parameters for SHOT on scene clouds: min_keypoint_support 0.02 (SHOT from many
/// views matches a segment sparsely; the verifier and the free-space check carry the rejection), and PPF
/// pose hypotheses for as many candidates as the vote keeps (they need no repeatable descriptor).
RecognizerParams scene_recognizer_defaults();
/// The matching parameters of SIFT beside SHOT (unit-length SIFT): a match within distance 0.7
/// (max_sq_dist 0.49; unrelated descriptors are about 1.0-1.2 apart).
MatchParams sift_match_defaults();
/// Makes every object's PPF table and revolution axis as a SceneRecognizer with `params` would (TrainedModels::
/// structures), on `threads` threads (0: every core), so that a database saved after it loads without making them;
/// train() calls it with scene_recognizer_defaults().
void store_model_structures(TrainedModels& models, const RecognizerParams& params = scene_recognizer_defaults(),
                            std::size_t threads = 0);
/// The support margin a database with a second descriptor type (SIFT) is recognised with when the
/// parameters leave RecognizerParams::support_margin at 0 (measured on the rendered sets; docs/tuning.md).
inline constexpr double kSiftSupportMargin = 0.1;
/// Sets PCL's console to print errors only (PCL warns about NaN points, which c2f clouds hold by design).
/// The tool calls it; a library user decides.
void quiet_pcl_console();

/// What making a SceneRecognizer took [ms]: reading the file, merging every surface's rows (the database
/// builder), the indices (a stored graph loaded, or an index built), and the Recognizer's per-model structures
/// (KD trees, PPF tables, revolution axes).
struct LoadTimings {
  double read = 0, database = 0, index = 0, models = 0, total = 0;
};

/// A loaded database ready to recognise.
class SceneRecognizer {
 public:
  /// The file stays mapped for as long as the recognizer lives: a database of format 5 searches its rows where they
  /// lie in the file. Replace a loaded database by renaming a new file onto it (as `c2f train` does); rewriting it
  /// in place (`cp` over it) would end the process or change the rows under the recognizer.
  /// @param make_index the merged descriptor index (see IndexFactory); empty: exact brute force, right up to
  ///        some 10^5 rows
  /// @throws c2f::invalid_argument on a missing, corrupt or truncated database file, radii out of proportion to
  ///         the models, or a descriptor type this build cannot compute (SIFT without the OpenCV adapter)
  explicit SceneRecognizer(const std::string& database_file,
                           const RecognizerParams& params = scene_recognizer_defaults(),
                           const IndexFactory& make_index = {});
  /// From trained models in memory (e.g. just trained).
  explicit SceneRecognizer(const TrainedModels& models, const RecognizerParams& params = scene_recognizer_defaults(),
                           const IndexFactory& make_index = {});
  const FeatureSettings& settings() const { return settings_; }
  const Recognizer<AnyIndex>& recognizer() const { return *rec_; }
  /// The recognizer's stages (Recognizer::stages), and their replacement (Recognizer::set_stages): before
  /// recognize() runs, not while it runs.
  const Recognizer<AnyIndex>::Stages& stages() const { return rec_->stages(); }
  void set_stages(Recognizer<AnyIndex>::Stages stages) { rec_->set_stages(std::move(stages)); }
  /// The index of each descriptor type (AnyIndex::name(): "brute_force", "hnsw (stored)", or the factory's
  /// name), the primary type first.
  const std::vector<std::string>& index_names() const { return index_names_; }
  const LoadTimings& load_timings() const { return load_timings_; }
  /// @throws c2f::invalid_argument on a scene with only NaNs
  /// @param explain optional: every segment's candidates and every hypothesis' end (see RecognitionExplanation)
  SceneResult recognize(const Scene& scene, const Log& log = {}, RecognitionExplanation* explain = nullptr) const;
  /// Draws every detection's posed model onto the (organized) scene's colours and writes a PNG.
  /// @throws c2f::invalid_argument when the scene is not organized
  void write_overlay(const Scene& scene, const SceneResult& result, const std::string& png) const;

 private:
  FeatureSettings settings_;
  std::unique_ptr<Recognizer<AnyIndex>> rec_;
  bool sift_ = false;  ///< the database has SIFT features: scenes get them too
  std::vector<std::string> index_names_;
  LoadTimings load_timings_;
  /// `in_place`: where the descriptors of `m` lie (read from a mapped file that `rows_owner` holds), or nullptr
  /// (they are in `m`)
  void init(TrainedModels&& m, const RecognizerParams& params, const IndexFactory& make_index,
            const detail::RowsInPlace* in_place = nullptr, const std::shared_ptr<const void>& rows_owner = {});
};

/// Writes an RGB8 image (row-major, top row first) as PNG.
void write_png(const std::string& file, const std::vector<std::uint8_t>& rgb, int width, int height);

/// Segments a scene; labels one per point.
SceneResult segment(const Scene& scene, const Log& log = {});
/// Writes the scene with a `label` field per point (organized like the input).
void write_labels(const Scene& scene, const std::vector<std::uint32_t>& labels, const std::string& out);

/// Segmentation quality against per-point ground-truth labels. Objects are labels >= min_object_label:
/// in the mOSD data 0 is NaN, 1-9 the supporting table, 20-29 the first object, 30-39 the second, ...
struct SegmentationScore {
  std::size_t objects = 0, matched = 0, over = 0, under = 0, segments = 0;
};
/// A ground-truth object is matched when one segment has IoU >= 0.5 with it; it is over-segmented when
/// no segment matches it and two or more segments each hold >= 10% of it; a segment is under-segmenting
/// when two or more objects each give >= 10% of their points and >= 10% of the segment's.
SegmentationScore score_segmentation(const std::vector<std::uint32_t>& truth, const std::vector<std::uint32_t>& found,
                                     std::uint32_t min_object_label = 10);

}  // namespace c2f::workflow

#ifndef C2F_SEPARATE_COMPILATION
#include "c2f/pcl/impl/workflow.hpp"
#include "c2f/pcl/scene_cloud.hpp"
#endif
