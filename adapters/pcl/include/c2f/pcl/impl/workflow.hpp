#pragma once
/// @file
/// The definitions of c2f/pcl/workflow.hpp. Included by it (header-only use), or, with
/// C2F_SEPARATE_COMPILATION defined, by exactly one translation unit of a program (see workflow.hpp).
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/png_io.h>
#include <pcl/point_types.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "c2f/bop/dataset.hpp"
#include "c2f/core/detail/timer.hpp"
#include "c2f/core/sampling.hpp"
#include "c2f/pcl/features.hpp"
#include "c2f/pcl/io.hpp"
#include "c2f/pcl/model_views.hpp"
#include "c2f/pcl/pipeline.hpp"
#include "c2f/pcl/scene_cloud.hpp"
#include "c2f/pcl/segmentation.hpp"
#include "c2f/pcl/workflow.hpp"
#include "c2f/search/brute_force_index.hpp"
#include "c2f/search/graph_index.hpp"
#ifdef C2F_HAVE_OPENCV_ADAPTER  // defined by the c2f::opencv target
#include "c2f/opencv/bop.hpp"
#include "c2f/opencv/pcl.hpp"
#include "c2f/opencv/sift.hpp"
#endif

#ifdef C2F_SEPARATE_COMPILATION
#define C2F_WORKFLOW_DECL
#else
#define C2F_WORKFLOW_DECL inline
#endif

namespace c2f::workflow {
namespace internal {
using c2f::detail::Clock;
using c2f::detail::ms_since;
}  // namespace internal

C2F_WORKFLOW_DECL void quiet_pcl_console() { pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS); }

C2F_WORKFLOW_DECL std::string FeatureSettings::to_json() const {
  nlohmann::json j{{"descriptor", color ? "SHOT1344" : "SHOT352"},
                   {"model_keypoint_radius", model_keypoint_radius},
                   {"scene_keypoint_radius", scene_keypoint_radius},
                   {"shot_radius", shot_radius},
                   {"sift", sift},
                   {"model_spacing", model_spacing}};
  return j.dump();
}

C2F_WORKFLOW_DECL bool have_sift() {
#ifdef C2F_HAVE_OPENCV_ADAPTER
  return true;
#else
  return false;
#endif
}

namespace internal {
// SIFT of an organized cloud's colour image, back-projected through its own points; `pixel` gets
// each kept keypoint's point index. False (nothing computed) for an unorganized cloud.
inline bool organized_sift(const pcl::PointCloud<PointT>& cloud, PointNormalCloud& keypoints,
                           DescriptorMatrix& descriptors, std::vector<std::size_t>* pixel = nullptr) {
#ifdef C2F_HAVE_OPENCV_ADAPTER
  if (!cloud.isOrganized() || cloud.height < 2) return false;
  const int w = int(cloud.width), h = int(cloud.height);
  cv::Mat color(h, w, CV_8UC3), xyz(h, w, CV_32FC3);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const PointT& p = cloud(std::size_t(u), std::size_t(v));
      color.at<cv::Vec3b>(v, u) = cv::Vec3b(p.b, p.g, p.r);
      xyz.at<cv::Vec3f>(v, u) = std::isfinite(p.z) ? cv::Vec3f(p.x, p.y, p.z) : cv::Vec3f(nan, nan, nan);
    }
  opencv::SiftParams sp;
  sp.contrast_threshold = 0.02;  // objects' prints: half OpenCV's default, as for model building
  const opencv::SiftFeatures f = opencv::sift_features(color, xyz, sp);
  keypoints.points = f.points;
  keypoints.normals = f.normals;
  descriptors = f.descriptors;
  if (pixel) {
    pixel->clear();
    for (const auto& k : f.keypoints2d)
      pixel->push_back(std::size_t(cvRound(k.pt.y)) * std::size_t(w) + std::size_t(cvRound(k.pt.x)));
  }
  return true;
#else
  (void)cloud, (void)keypoints, (void)descriptors, (void)pixel;
  return false;
#endif
}
}  // namespace internal

C2F_WORKFLOW_DECL FeatureSettings FeatureSettings::from_json(const std::string& text) {
  FeatureSettings s;
  try {
    const auto j = nlohmann::json::parse(text);
    s.color = j.at("descriptor").get<std::string>() == "SHOT1344";
    s.model_keypoint_radius = j.at("model_keypoint_radius").get<float>();
    s.scene_keypoint_radius = j.at("scene_keypoint_radius").get<float>();
    s.shot_radius = j.at("shot_radius").get<float>();
    s.sift = j.value("sift", false);
    for (const float r : {s.model_keypoint_radius, s.scene_keypoint_radius, s.shot_radius})
      detail::require(std::isfinite(r) && r > 0.0f && r <= 10.0f, "the database's radii must be in (0, 10] m, one is ",
                      r);
    s.model_spacing = j.value("model_spacing", 0.0f);
    detail::require(std::isfinite(s.model_spacing) && s.model_spacing >= 0.0f && s.model_spacing < 1.0f,
                    "the database's model spacing is ", s.model_spacing, " m (0 to 1 m expected)");
  } catch (const nlohmann::json::exception& e) {
    detail::throw_invalid("the database's feature settings are unreadable: ", e.what());
  }
  return s;
}

namespace internal {
inline pcl_adapter::FeatureParams feature_params(const FeatureSettings& s, bool scene) {
  pcl_adapter::FeatureParams p;
  p.keypoint_radius = scene ? s.scene_keypoint_radius : s.model_keypoint_radius;
  p.shot_radius = s.shot_radius;
  p.color = s.color;
  p.num_threads = s.threads;
  p.mask_support = scene;  // scene descriptors see the segments, not the table (the models have none)
  return p;
}
}  // namespace internal

C2F_WORKFLOW_DECL Eigen::Matrix4f read_pose(const std::string& file) {
  std::ifstream in(file);
  detail::require(bool(in), "cannot read pose '", file, "': no such file or unreadable");
  Eigen::Matrix4f T;
  for (int i = 0; i < 16; ++i) {
    in >> T(i / 4, i % 4);
    detail::require(bool(in), "pose '", file, "': expected 16 numbers (4 rows of 4), read ", i);
  }
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>();
  detail::require(T.allFinite() && (R.transpose() * R - Eigen::Matrix3f::Identity()).norm() < 1e-3f &&
                      R.determinant() > 0 && T.row(3).isApprox(Eigen::RowVector4f(0, 0, 0, 1)),
                  "pose '", file, "' is not a rigid transform");
  return T;
}

C2F_WORKFLOW_DECL std::vector<ModelSource> model_sources(const std::string& path, const char* option) {
  namespace fs = std::filesystem;
  detail::require(fs::exists(path), option, " '", path, "': no such file or directory");
  auto is_cloud = [](const fs::path& p) { return p.extension() == ".pcd" || p.extension() == ".ply"; };
  std::vector<ModelSource> out;
  // a model file: one view, or one per label of a labelled PCD
  auto model_file = [](const fs::path& f) {
    ModelSource m{f.stem().string(), {{f.string(), Eigen::Matrix4f::Identity(), -1}}};
    if (f.extension() != ".pcd") return m;
    const io::PcdHeader header = io::check_pcd(f.string());  // checked before anything trusts it
    if (header.find("label") == header.fields.size()) return m;
    const auto labels = pcl_adapter::load_blob(f.string()).to_cloud<pcl::Label>();
    std::vector<std::uint32_t> distinct;
    for (const auto& l : *labels) distinct.push_back(l.label);
    std::sort(distinct.begin(), distinct.end());
    distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
    if (distinct.size() < 2) return m;
    m.views.clear();
    for (std::uint32_t l : distinct) m.views.push_back({f.string(), Eigen::Matrix4f::Identity(), std::int64_t(l)});
    return m;
  };
  if (fs::is_regular_file(path)) {
    detail::require(is_cloud(path), option, " '", path, "' is not a .pcd or .ply file");
    return {model_file(path)};
  }
  if (bop::is_models_dir(path)) {  // BOP: obj_NNNNNN.ply in millimetres, listed by models_info.json
    for (const auto& [id, info] : bop::read_models_info((fs::path(path) / "models_info.json").string())) {
      const fs::path f = fs::path(path) / (info.name + ".ply");
      detail::require(fs::is_regular_file(f), option, " '", path, "': models_info.json lists object ", id,
                      " but there is no '", f.string(), "'");
      ModelSource m{info.name, {{f.string(), Eigen::Matrix4f::Identity(), -1}}};
      m.scale = 1e-3;
      m.bop_id = id;
      out.push_back(std::move(m));
    }
    return out;
  }
  std::vector<fs::path> entries;
  for (const auto& e : fs::directory_iterator(path)) entries.push_back(e.path());
  std::sort(entries.begin(), entries.end());
  for (const fs::path& e : entries) {
    if (fs::is_regular_file(e) && is_cloud(e)) out.push_back(model_file(e));
    if (!fs::is_directory(e)) continue;
    std::vector<fs::path> views;
    for (const auto& v : fs::directory_iterator(e))
      if (v.is_regular_file() && is_cloud(v.path())) views.push_back(v.path());
    std::sort(views.begin(), views.end());
    if (views.empty()) continue;
    ModelSource m{e.filename().string(), {}};
    for (const fs::path& v : views) {
      fs::path pose = v;
      pose.replace_extension(".txt");
      detail::require(fs::exists(pose), option, ": view '", v.string(), "' has no pose file '", pose.string(), "'");
      m.views.push_back({v.string(), read_pose(pose.string())});
    }
    out.push_back(std::move(m));
  }
  detail::require(!out.empty(), option, " '", path, "' holds no .pcd / .ply model and no folder of views");
  return out;
}

namespace internal {
// The points of one label of a model PCD, with a viewpoint that turns normals the way the file's face:
// far out along their mean (a view's normals all face its camera), or, without normals in the file,
// out from the model's centre.
inline pcl::PointCloud<PointT>::Ptr labelled_view(const ModelView& view) {
  const pcl_adapter::CloudBlob blob = pcl_adapter::load_blob(view.file);
  const auto all = blob.to_cloud<PointT>();
  const auto labels = blob.to_cloud<pcl::Label>();
  const bool with_normals = blob.has_field("normal_x");
  pcl::PointCloud<pcl::Normal>::Ptr normals;
  if (with_normals) normals = blob.to_cloud<pcl::Normal>();
  pcl::PointCloud<PointT>::Ptr out(new pcl::PointCloud<PointT>);
  Eigen::Vector3f mean_normal = Eigen::Vector3f::Zero(), centre = Eigen::Vector3f::Zero(),
                  model_centre = Eigen::Vector3f::Zero();
  std::size_t n_all = 0;
  for (std::size_t i = 0; i < all->size(); ++i) {
    const Eigen::Vector3f p = (*all)[i].getVector3fMap();
    if (!p.allFinite()) continue;
    model_centre += p, ++n_all;
    if (std::int64_t((*labels)[i].label) != view.label) continue;
    out->push_back((*all)[i]);
    centre += p;
    if (with_normals && (*normals)[i].getNormalVector3fMap().allFinite())
      mean_normal += (*normals)[i].getNormalVector3fMap();
  }
  detail::require(!out->empty(), "model '", view.file, "': label ", view.label, " has no finite point");
  centre /= float(out->size());
  model_centre /= float(std::max<std::size_t>(n_all, 1));
  Eigen::Vector3f dir = mean_normal.norm() > 1e-6f ? mean_normal.normalized() : Eigen::Vector3f(centre - model_centre);
  if (dir.norm() < 1e-6f) dir = Eigen::Vector3f::UnitZ();
  const Eigen::Vector3f viewpoint = centre + 10.0f * dir.normalized();
  out->sensor_origin_ = Eigen::Vector4f(viewpoint.x(), viewpoint.y(), viewpoint.z(), 0.0f);
  return out;
}

/// The views to train of one model: the recorded views of a folder or a labelled PCD as they are; a model
/// file in its units (ModelSource::scale) as one view, or, when it is a complete 3D model, as views rendered
/// from a sphere of viewpoints (FeatureSettings::model_views), made one at a time.
class SourceViews {
 public:
  SourceViews(const ModelSource& src, const FeatureSettings& settings, const Log& log) : src_(src) {
    if (src.views.size() != 1 || src.views.front().label >= 0) return;
    const std::string& file = src.views.front().file;
    ModelViewParams vp;
    vp.num_threads = std::size_t(std::max(0, settings.threads));
    file_ = std::make_unique<pcl_adapter::ModelFileViews<PointT>>(file, src.scale, settings.model_views, vp);
    if (!log) return;
    if (src.scale <= 0.0 && file_->scale() != 1.0)
      log("  '" + file + "' spans more than 10 units: read as millimetres (no object to grasp is 10 m long)");
    const std::string faces = "faces " + std::to_string(int(std::lround(42 * file_->coverage()))) + " of 42 directions";
    if (const ModelViewRenderer* r = file_->renderer())
      log("  '" + file + "': a complete model (" + faces + ", diameter " + std::to_string(r->geometry().diameter) +
          " m, spacing " + std::to_string(r->geometry().spacing) + " m): " + std::to_string(r->size()) +
          " views rendered from " + std::to_string(r->distance()) + " m");
    else if (file_->coverage() >= 0)
      log("  '" + file + "': " + faces + ": trained as one recorded view");
  }
  std::size_t size() const { return file_ ? file_->size() : src_.views.size(); }
  /// The model's diameter [m] (approximate_diameter): of the model file, or of the first, middle and last
  /// recorded views together in the model frame.
  double diameter() const {
    if (file_) return file_->diameter();
    std::vector<std::size_t> picks{0};
    if (size() > 2) picks.push_back(size() / 2);
    if (size() > 1) picks.push_back(size() - 1);
    std::vector<Eigen::Vector3f> pts;
    for (std::size_t i : picks) {
      const auto [c, T] = view(i);
      const Eigen::Isometry3f T_model_view(Eigen::Isometry3f(T).inverse());
      const std::size_t step = std::max<std::size_t>(1, c->size() / 20000);
      for (std::size_t k = 0; k < c->size(); k += step)
        if (std::isfinite((*c)[k].z)) pts.push_back(T_model_view * (*c)[k].getVector3fMap());
    }
    Eigen::Matrix3Xf P(3, Eigen::Index(pts.size()));
    for (std::size_t k = 0; k < pts.size(); ++k) P.col(Eigen::Index(k)) = pts[k];
    return approximate_diameter(P);
  }
  /// The cloud of view i [m] and its pose T_view_model.
  std::pair<pcl::PointCloud<PointT>::Ptr, Eigen::Matrix4f> view(std::size_t i) const {
    if (file_) return file_->view(i);
    const ModelView& v = src_.views[i];
    return {v.label < 0 ? pcl_adapter::load_cloud<PointT>(v.file) : labelled_view(v), v.T_view_model};
  }
  std::string name(std::size_t i) const {
    return file_ && file_->rendered() ? src_.views.front().file + " (rendered view " + std::to_string(i) + ")"
                                      : src_.views[i].file;
  }

 private:
  const ModelSource& src_;
  std::unique_ptr<pcl_adapter::ModelFileViews<PointT>> file_;  ///< a model file
};
}  // namespace internal

C2F_WORKFLOW_DECL TrainedModels train(const std::vector<std::string>& files, const FeatureSettings& settings,
                                      const Log& log) {
  std::vector<ModelSource> sources;
  for (const std::string& f : files)
    sources.push_back({std::filesystem::path(f).stem().string(), {{f, Eigen::Matrix4f::Identity()}}});
  return train(sources, settings, log);
}

namespace internal {
/// Refuses radii out of proportion to the models: a SHOT support over twice the largest model's diameter
/// (every scene keypoint's neighbourhood would hold most of the scene: 48 s and 1.5 GB per scene at 50 m),
/// or keypoints farther apart than the largest model is wide (an object would get none).
inline void check_radii(const FeatureSettings& s, double max_diameter, const char* what) {
  if (!(max_diameter > 0)) return;
  detail::require(s.shot_radius <= 2 * max_diameter, what, ": a SHOT radius of ", s.shot_radius, " m is ",
                  double(s.shot_radius) / max_diameter, " times the largest model's diameter (", max_diameter,
                  " m); at most twice it");
  const float keypoints = std::max(s.model_keypoint_radius, s.scene_keypoint_radius);
  detail::require(keypoints <= max_diameter, what, ": keypoints ", keypoints,
                  " m apart are farther apart than the largest model is wide (", max_diameter, " m)");
}
}  // namespace internal

C2F_WORKFLOW_DECL FeatureSettings resolve_scale(FeatureSettings s, const std::vector<double>& diameters,
                                                const Log& log) {
  detail::require(s.model_keypoint_radius >= 0 && s.scene_keypoint_radius >= 0 && s.shot_radius >= 0 &&
                      std::isfinite(s.model_keypoint_radius) && std::isfinite(s.scene_keypoint_radius) &&
                      std::isfinite(s.shot_radius),
                  "train: the keypoint and SHOT radii must be finite and >= 0 [m] (0: from the models' size)");
  if (s.model_keypoint_radius > 0 && s.scene_keypoint_radius > 0 && s.shot_radius > 0) return s;
  bool any = false;
  for (double x : diameters) any = any || (x > 0 && std::isfinite(x));
  detail::require(any, "train: no model has a size to derive the radii from; give --shot-radius and --keypoint-radius");
  const SizeRadii r = radii_for_size(diameters);
  const double median = r.median_diameter;
  const bool shot_given = s.shot_radius > 0;
  if (!shot_given) s.shot_radius = r.shot_radius;
  const float keypoints =  // a quarter of the SHOT radius, given or derived, to the millimetre (at least 1 mm)
      shot_given ? float(std::max(1.0, std::round(250.0 * double(s.shot_radius))) / 1000.0) : r.keypoint_radius;
  if (s.model_keypoint_radius <= 0) s.model_keypoint_radius = keypoints;
  if (s.scene_keypoint_radius <= 0) s.scene_keypoint_radius = keypoints;
  if (log)
    log("radii from the models' median diameter " + std::to_string(median) + " m: SHOT " +
        std::to_string(s.shot_radius) + (shot_given ? " m (given)" : " m (a quarter of it)") + ", keypoints every " +
        std::to_string(s.model_keypoint_radius) + " m (model) / " + std::to_string(s.scene_keypoint_radius) +
        " m (scene)");
  return s;
}

namespace internal {
/// What training one object's views gathers besides its surfaces: each view's dense part and the counts.
struct ObjectViews {
  std::vector<PointNormalCloud> dense;
  std::vector<Eigen::Matrix3Xf> dense_rgb;  // per view, empty where the cloud has no colour
  std::size_t points = 0, keypoints = 0, dropped = 0, skipped = 0, sift_keypoints = 0, sift_views = 0;
};

/// A view's points and normals in the model frame: p_model = T_view_model^-1 p_view.
inline PointNormalCloud to_model(PointNormalCloud c, const Eigen::Isometry3f& T_model_view) {
  c.points = T_model_view * c.points;
  c.normals = T_model_view.linear() * c.normals;
  return c;
}

/// View `vi`'s features into `o` (a surface, its SIFT beside it) and `acc` (its dense part); a view without
/// enough descriptors is skipped and logged, or refused where it is the object's only view.
inline void train_view(const SourceViews& views, std::size_t vi, const FeatureSettings& settings,
                       const pcl_adapter::FeatureParams& params, TrainedObject& o, ObjectViews& acc,
                       std::vector<float>& spacings, const Log& log) {
  const auto [cloud, T_view_model] = views.view(vi);
  const std::string view_name = views.name(vi);
  acc.points += cloud->size();
  pcl_adapter::CloudFeatures f;
  try {
    f = pcl_adapter::extract_features(*cloud, params);
  } catch (const c2f::invalid_argument& e) {
    if (views.size() == 1) detail::throw_invalid("model '", view_name, "': ", e.what());
    ++acc.skipped;
    if (log) log("  skipped view '" + view_name + "': " + e.what());
    return;
  }
  if (f.keypoints.size() < 3) {
    detail::require(views.size() > 1, "model '", view_name, "' gives only ", f.keypoints.size(),
                    " keypoints with descriptors; at least 3 are needed");
    ++acc.skipped;
    if (log) log("  skipped view '" + view_name + "': " + std::to_string(f.keypoints.size()) + " keypoints");
    return;
  }
  const Eigen::Isometry3f T_model_view(Eigen::Isometry3f(T_view_model).inverse());
  o.surfaces.push_back({to_model(pcl_adapter::keypoint_cloud(f), T_model_view), f.descriptors});
  acc.dense.push_back(to_model(pcl_adapter::dense_surface(f), T_model_view));
  acc.dense_rgb.emplace_back(3, f.colours.cols() > 0 ? Eigen::Index(f.dense.size()) : 0);
  for (Eigen::Index k = 0; k < acc.dense_rgb.back().cols(); ++k)
    acc.dense_rgb.back().col(k) = f.colours.col(Eigen::Index(f.dense[std::size_t(k)]));
  acc.keypoints += f.keypoints.size();
  if (vi < 3) spacings.push_back(pcl_adapter::cloud_resolution(f.surface.points, 500));
  PointNormalCloud sk;
  DescriptorMatrix sd;
  if (settings.sift && organized_sift(*cloud, sk, sd) && sk.points.cols() >= 3) {
    o.extra[0].push_back({to_model(std::move(sk), T_model_view), std::move(sd), std::int64_t(o.surfaces.size() - 1)});
    acc.sift_keypoints += std::size_t(o.extra[0].back().descriptors.rows());
    ++acc.sift_views;
  }
  acc.dropped += f.dropped_descriptors;
}

/// The object's dense model: its only view's, or the union of the views thinned to the dense spacing; with the
/// colours where every view has them.
inline void dense_model(ObjectViews& acc, TrainedObject& o) {
  const bool coloured =
      std::all_of(acc.dense_rgb.begin(), acc.dense_rgb.end(), [](const Eigen::Matrix3Xf& c) { return c.cols() > 0; });
  if (acc.dense.size() == 1) {
    o.dense = std::move(acc.dense.front());
    if (coloured) o.dense_colours = std::move(acc.dense_rgb.front());
    return;
  }
  Eigen::Index n = 0;
  for (const auto& d : acc.dense) n += d.points.cols();
  PointNormalCloud all;
  all.points.resize(3, n);
  all.normals.resize(3, n);
  Eigen::Matrix3Xf rgb(3, coloured ? n : 0);
  n = 0;
  for (std::size_t v = 0; v < acc.dense.size(); ++v) {
    const PointNormalCloud& d = acc.dense[v];
    all.points.middleCols(n, d.points.cols()) = d.points;
    all.normals.middleCols(n, d.points.cols()) = d.normals;
    if (coloured) rgb.middleCols(n, d.points.cols()) = acc.dense_rgb[v];
    n += d.points.cols();
  }
  const std::vector<std::size_t> kept = uniform_sample(all.points, pcl_adapter::FeatureParams{}.dense_radius);
  o.dense = select_points(all, kept);
  if (coloured) {
    o.dense_colours.resize(3, Eigen::Index(kept.size()));
    for (std::size_t k = 0; k < kept.size(); ++k) o.dense_colours.col(Eigen::Index(k)) = rgb.col(Eigen::Index(kept[k]));
  }
}

/// One model's trained-line of the log.
inline std::string trained_line(const TrainedObject& o, const ObjectViews& acc, bool sift, double ms) {
  return "trained '" + o.name + "': " + std::to_string(o.surfaces.size()) + " surface(s) from " +
         std::to_string(acc.points) + " points, " + std::to_string(acc.keypoints) + " keypoints (" +
         std::to_string(acc.dropped) + " dropped: invalid reference frame" +
         (acc.skipped ? ", " + std::to_string(acc.skipped) + " views skipped" : "") + "), " +
         (sift
              ? std::to_string(acc.sift_keypoints) + " SIFT keypoints in " + std::to_string(acc.sift_views) + " views, "
              : std::string()) +
         "dense model " + std::to_string(o.dense.points.cols()) + " points (diameter " +
         std::to_string(approximate_diameter(o.dense.points)) + " m), " + std::to_string(int(ms)) + " ms";
}

/// One object from its views: a surface per view that gives descriptors, the dense model of them all.
inline TrainedObject train_object(const ModelSource& src, const SourceViews& views, const FeatureSettings& settings,
                                  const pcl_adapter::FeatureParams& params, std::vector<float>& spacings,
                                  const Log& log) {
  const auto t0 = Clock::now();
  TrainedObject o;
  o.name = src.name;
  if (settings.sift) o.extra.resize(1);
  ObjectViews acc;
  for (std::size_t vi = 0; vi < views.size(); ++vi) train_view(views, vi, settings, params, o, acc, spacings, log);
  detail::require(!o.surfaces.empty(), "model '", src.name, "': no view gives descriptors");
  if (settings.sift && acc.sift_views == 0 && log)
    log("  no SIFT features for '" + src.name + "': SIFT needs organized views (colour images)");
  dense_model(acc, o);
  if (log) log(trained_line(o, acc, settings.sift, ms_since(t0)));
  return o;
}
}  // namespace internal

C2F_WORKFLOW_DECL TrainedModels train(const std::vector<ModelSource>& models, const FeatureSettings& given,
                                      const Log& log) {
  detail::require(!models.empty(), "train: no model file given");
  detail::require(!given.sift || have_sift(), "train: SIFT needs the OpenCV adapter, which this build lacks");
  std::vector<std::unique_ptr<internal::SourceViews>> sources;
  std::vector<double> diameters;
  for (const ModelSource& src : models) {
    sources.push_back(std::make_unique<internal::SourceViews>(src, given, log));
    diameters.push_back(sources.back()->diameter());
  }
  FeatureSettings settings = resolve_scale(given, diameters, log);
  internal::check_radii(settings, *std::max_element(diameters.begin(), diameters.end()), "train");
  TrainedModels m;
  std::vector<float> spacings;  // of the first views of each model
  if (settings.sift) m.extra_types = {"sift"};
  const pcl_adapter::FeatureParams params = internal::feature_params(settings, false);
  for (std::size_t si = 0; si < models.size(); ++si)
    m.objects.push_back(internal::train_object(models[si], *sources[si], settings, params, spacings, log));
  spacings.erase(std::remove_if(spacings.begin(), spacings.end(), [](float x) { return !(x > 0.0f); }), spacings.end());
  if (!spacings.empty()) {
    std::nth_element(spacings.begin(), spacings.begin() + std::ptrdiff_t(spacings.size() / 2), spacings.end());
    settings.model_spacing = spacings[spacings.size() / 2];
  }
  m.metadata = settings.to_json();
  store_model_structures(m, scene_recognizer_defaults(), std::size_t(std::max(0, settings.threads)));
  return m;
}

C2F_WORKFLOW_DECL void store_model_structures(TrainedModels& m, const RecognizerParams& params, std::size_t threads) {
  std::vector<IndexedCloud<KdTreeIndex>> models;
  for (const TrainedObject& o : m.objects) models.emplace_back(o.dense.points, o.dense.normals);
  m.structures = make_model_structures(models, model_diameters(models), params.ppf_candidates > 0, params.ppf,
                                       params.revolution, resolve_threads(threads));
}

C2F_WORKFLOW_DECL Scene Scene::load(const std::string& file, double scale) {
  const auto t0 = internal::Clock::now();
  detail::require(scale >= 0.0 && std::isfinite(scale), "scene '", file, "': the scale must be >= 0 (0: auto)");
  const pcl_adapter::CloudBlob blob = pcl_adapter::load_blob(file);
  Scene s;
  s.file_ = file;
  const pcl::PointCloud<PointT>::Ptr cloud = blob.to_cloud<PointT>();
  if (scale == 0.0) {  // the median distance from the sensor of up to 10^4 finite points
    std::vector<float> d;
    const std::size_t step = std::max<std::size_t>(1, cloud->size() / 10000);
    const Eigen::Vector3f o = cloud->sensor_origin_.head<3>();
    for (std::size_t i = 0; i < cloud->size(); i += step)
      if ((*cloud)[i].getVector3fMap().allFinite()) d.push_back(((*cloud)[i].getVector3fMap() - o).norm());
    if (!d.empty()) std::nth_element(d.begin(), d.begin() + std::ptrdiff_t(d.size() / 2), d.end());
    scale = !d.empty() && d[d.size() / 2] > 20.0f ? 1e-3 : 1.0;
  }
  if (scale != 1.0) {
    for (auto& p : *cloud) p.getVector3fMap() *= float(scale);
    cloud->sensor_origin_.head<3>() *= float(scale);
  }
  s.scale_ = scale;
  s.cloud_ = std::make_shared<const Cloud>(Cloud{cloud});
  if (blob.has_field("label")) {
    const auto labelled = blob.to_cloud<pcl::Label>();
    s.labels_.reserve(labelled->size());
    for (const auto& p : *labelled) s.labels_.push_back(p.label);
  }
  s.load_ms_ = internal::ms_since(t0);
  return s;
}
C2F_WORKFLOW_DECL Scene Scene::load_bop(const std::string& scene_dir, int im_id) {
  const auto t0 = internal::Clock::now();
  Scene s;
  s.file_ = (std::filesystem::path(scene_dir).filename().string().empty()
                 ? std::filesystem::path(scene_dir).parent_path().filename()
                 : std::filesystem::path(scene_dir).filename())
                .string() +
            "/" + std::to_string(im_id);
#ifdef C2F_HAVE_OPENCV_ADAPTER
  opencv::DepthRange range;
  range.max_depth = 10.0f;
  s.cloud_ = std::make_shared<const Cloud>(
      Cloud{opencv::frame_cloud<PointT>(opencv::read_bop_image(scene_dir, im_id), range)});
#else
  (void)im_id;
  detail::throw_invalid("BOP scenes: this build has no OpenCV adapter to read their PNG images");
#endif
  s.load_ms_ = internal::ms_since(t0);
  return s;
}

C2F_WORKFLOW_DECL std::vector<int> bop_image_ids(const std::string& scene_dir) {
#ifdef C2F_HAVE_OPENCV_ADAPTER
  return opencv::bop_image_ids(scene_dir);
#else
  detail::throw_invalid("BOP scenes: this build has no OpenCV adapter to read their PNG images ('", scene_dir, "')");
#endif
}

C2F_WORKFLOW_DECL unsigned Scene::width() const { return cloud_->points->width; }
C2F_WORKFLOW_DECL unsigned Scene::height() const { return cloud_->points->height; }
C2F_WORKFLOW_DECL std::size_t Scene::size() const { return cloud_->points->size(); }

C2F_WORKFLOW_DECL RecognizerParams scene_recognizer_defaults() {
  RecognizerParams p;
  p.min_keypoint_support = 0.02;
  p.ppf_candidates = p.voting.max_objects;  // pose hypotheses that need no repeatable descriptor (docs/tuning.md)
  p.matching.quantized_ranking = true;      // candidates' rows ranked by 7-bit codes before the exact re-rank
  return p;
}

C2F_WORKFLOW_DECL MatchParams sift_match_defaults() {
  MatchParams mp;
  mp.max_sq_dist = 0.49f;
  mp.quantized_ranking = true;
  return mp;
}

C2F_WORKFLOW_DECL SceneRecognizer::SceneRecognizer(const std::string& file, const RecognizerParams& params,
                                                   const IndexFactory& make_index) {
  const auto t0 = detail::Clock::now();
  // mapped for as long as the databases use it: a file of format 5 holds each descriptor type's rows as one block,
  // which the database keeps as a view of the mapping (older formats' rows are copied once, from the file)
  const auto f = std::make_shared<const detail::MappedFile>(file);
  detail::RowsInPlace rows;
  const std::shared_ptr<const void> owner = f->mapped() ? f : nullptr;  // a file read into memory: nothing kept
  TrainedModels m = detail::parse_trained_models(f->data(), f->size(), file, &rows, params.num_threads, owner);
  f->advise_kept();  // read through once (the checksum); kept and searched from here on
  const double read = detail::ms_since(t0);
  init(std::move(m), params, make_index, &rows, owner);
  load_timings_.read = read;
  load_timings_.total += read;
}

C2F_WORKFLOW_DECL SceneRecognizer::SceneRecognizer(const TrainedModels& m, const RecognizerParams& params,
                                                   const IndexFactory& make_index) {
  init(TrainedModels(m), params, make_index);  // copied once (the primary rows then moved into the database)
}

namespace internal {
/// SHOT-colour rows are the shape histogram (352 values) and the colour histogram (992). Without the shape part PCL
/// writes the colour histogram first and leaves the last 352 values zero: a database whose rows end so has no shape
/// part (an early c2f wrote such databases at `--threads 0`; docs/history/ has it), while scenes are described
/// with both parts, so such a database would match nothing: refused.
inline void check_shot_color_rows(const TrainedModels& m, const FeatureSettings& settings,
                                  const detail::RowsInPlace* in_place) {
  if (!settings.color) return;
  for (std::size_t o = 0; o < m.objects.size(); ++o)
    for (std::size_t i = 0; i < m.objects[o].surfaces.size(); ++i) {
      const TrainedSurface& s = m.objects[o].surfaces[i];
      const Eigen::Index n = in_place ? s.keypoints.points.cols() : s.descriptors.rows();
      if (n == 0 || s.descriptors.cols() != 1344) continue;
      const char* rows = in_place ? (*in_place)[0][o][i] : reinterpret_cast<const char*>(s.descriptors.data());
      float most = 0.0f;
      for (Eigen::Index r = 0; r < n; ++r)
        for (Eigen::Index c = 1344 - 352; c < 1344; ++c) {
          float v;  // at any alignment in a file's bytes
          std::memcpy(&v, rows + sizeof(float) * std::size_t(r * 1344 + c), sizeof(float));
          most = std::max(most, std::abs(v));
        }
      detail::require(most > 0.0f, "the database's SHOT-colour descriptors have no shape part (object '",
                      m.objects[o].name, "'): it was trained by a c2f that left it out at --threads 0; train it again");
      return;  // one surface tells: every surface of a database is described alike
    }
}

/// Adds the surfaces of descriptor type `type` (0: primary, t + 1: extra type t) to a builder as
/// TrainedModels::add_to / add_extra_to do (the primary descriptors moved), or with their rows in place.
inline void add_type_to(TrainedModels& m, std::size_t type, const detail::RowsInPlace* in_place,
                        const std::shared_ptr<const void>& rows_owner, FeatureDatabaseBuilder& b) {
  if (in_place) {
    detail::add_rows_in_place(m, type, *in_place, b);
    if (rows_owner) b.keep_rows_in_place(rows_owner);
  } else if (type == 0) {
    m.move_to(b);
  } else {
    m.add_extra_to(b, type - 1);
  }
}
}  // namespace internal

C2F_WORKFLOW_DECL void SceneRecognizer::init(TrainedModels&& m, const RecognizerParams& params,
                                             const IndexFactory& make_index, const detail::RowsInPlace* in_place,
                                             const std::shared_ptr<const void>& rows_owner) {
  const auto t0 = detail::Clock::now();
  settings_ = FeatureSettings::from_json(m.metadata);
  internal::check_shot_color_rows(m, settings_, in_place);
  settings_.threads = int(std::min<std::size_t>(params.num_threads, 4096));  // the scene's features too
  double max_diameter = 0;
  for (const TrainedObject& o : m.objects) max_diameter = std::max(max_diameter, approximate_diameter(o.dense.points));
  internal::check_radii(settings_, max_diameter, "the database");
  const std::size_t threads = std::size_t(std::max(0, settings_.threads));
  auto t_merge = detail::Clock::now();
  auto index = [&](std::size_t type) {
    return [&, type](DescriptorView v) {
      const auto t_index = detail::Clock::now();
      load_timings_.database += detail::ms_since(t_merge);  // merged: the builder's work up to the index
      AnyIndex i;
      if (make_index) {
        i = make_index(v);
      } else if (const StoredGraph* g = m.graph(type)) {
        i = AnyIndex(GraphIndex::load(g->bytes, v, "the database's stored graph", true, threads), "hnsw (stored)");
      } else {
        BruteForceParams bp;
        bp.num_threads = threads;
        i = AnyIndex(BruteForceIndex(v, bp), "brute_force");
      }
      index_names_.push_back(i.name());
      load_timings_.index += detail::ms_since(t_index);
      return i;
    };
  };
  FeatureDatabaseBuilder b;
  internal::add_type_to(m, 0, in_place, rows_owner, b);  // the rows are merged once, not copied first
  RecognizerParams p = params;
  if (!m.extra_types.empty() && p.support_margin == 0.0) p.support_margin = kSiftSupportMargin;
  auto db = b.build(index(0));
  const auto t_models = detail::Clock::now();
  rec_ = std::make_unique<Recognizer<AnyIndex>>(std::move(db), m.dense_models(), p, std::move(m.structures));
  load_timings_.models = detail::ms_since(t_models);
  for (std::size_t o = 0; o < m.objects.size(); ++o)  // the print picks among a mug's turns (colours of the views)
    if (m.objects[o].dense_colours.cols() > 0) rec_->set_model_colours(o, m.objects[o].dense_colours);
  for (std::size_t t = 0; t < m.extra_types.size(); ++t) {
    detail::require(m.extra_types[t] == "sift", "the database has descriptor type '", m.extra_types[t],
                    "', which this c2f cannot compute");
    detail::require(have_sift(), "the database holds SIFT features, but this build has no OpenCV adapter");
    t_merge = detail::Clock::now();
    FeatureDatabaseBuilder e;
    internal::add_type_to(m, t + 1, in_place, rows_owner, e);
    if (e.num_surfaces() == 0) continue;
    rec_->add_descriptor_type(e.build(index(t + 1)), sift_match_defaults());
    sift_ = true;
  }
  load_timings_.total = detail::ms_since(t0);
}

C2F_WORKFLOW_DECL DepthImage depth_image(const Scene& sc, std::string* why) {
  const pcl::PointCloud<PointT>& scene = *sc.cloud().points;
  if (scene.height <= 1) return {};
  Eigen::Matrix3Xf xyz(3, Eigen::Index(scene.size()));
  for (std::size_t i = 0; i < scene.size(); ++i) xyz.col(Eigen::Index(i)) = scene[i].getVector3fMap();
  try {
    return DepthImage::from_organized(xyz, int(scene.width), int(scene.height));
  } catch (const c2f::invalid_argument& e) {
    if (why) *why = e.what();
    return {};  // too few points to fix the intrinsics, or not a camera frame
  }
}

C2F_WORKFLOW_DECL std::vector<std::size_t> thinned_points(const Scene& sc, float spacing) {
  const pcl::PointCloud<PointT>& cloud = *sc.cloud().points;
  if (!(spacing > 0.0f) || (cloud.isOrganized() && cloud.height > 1) || cloud.size() < 1000) return {};
  Eigen::Matrix3Xf points(3, Eigen::Index(cloud.size()));
  for (std::size_t i = 0; i < cloud.size(); ++i) points.col(Eigen::Index(i)) = cloud[i].getVector3fMap();
  std::vector<std::size_t> kept = uniform_sample(points, spacing);
  if (kept.size() * 2 > cloud.size()) return {};
  return kept;
}

namespace internal {
// thinned_points() as a cloud (null where the scene is not thinned), logged
inline pcl::PointCloud<PointT>::Ptr thin_scene(const Scene& sc, float spacing, std::vector<std::size_t>& kept,
                                               const Log& log) {
  kept = thinned_points(sc, spacing);
  if (kept.empty()) return nullptr;
  const pcl::PointCloud<PointT>& cloud = *sc.cloud().points;
  auto out = pcl::make_shared<pcl::PointCloud<PointT>>();
  out->reserve(kept.size());
  for (std::size_t i : kept) out->push_back(cloud[i]);
  out->sensor_origin_ = cloud.sensor_origin_;
  out->sensor_orientation_ = cloud.sensor_orientation_;
  if (log)
    log("thinned the scene from " + std::to_string(cloud.size()) + " to " + std::to_string(kept.size()) +
        " points, the models' spacing (" + std::to_string(1e3 * spacing) + " mm)");
  return out;
}

// SIFT keypoints of an organized scene given to the segment of their pixel (none on the background), as each
// segment's extra descriptor type; returns how many (0 where the scene has no colour image)
inline std::size_t segment_sift(const pcl::PointCloud<PointT>& scene, const std::vector<std::uint32_t>& labels,
                                std::vector<SceneSegment>& segments, const Log& log) {
  PointNormalCloud sk;
  DescriptorMatrix sd;
  std::vector<std::size_t> pixel;
  if (!organized_sift(scene, sk, sd, &pixel)) return 0;
  std::vector<std::vector<Eigen::Index>> of(segments.size());
  for (std::size_t k = 0; k < pixel.size(); ++k)
    if (const std::uint32_t l = labels[pixel[k]]; l > 0 && l <= segments.size()) of[l - 1].push_back(Eigen::Index(k));
  std::size_t n = 0;
  for (std::size_t s = 0; s < segments.size(); ++s) {
    SegmentFeatures sf;
    sf.keypoints.resize(3, Eigen::Index(of[s].size()));
    sf.descriptors.resize(Eigen::Index(of[s].size()), sd.cols());
    for (std::size_t j = 0; j < of[s].size(); ++j) {
      sf.keypoints.col(Eigen::Index(j)) = sk.points.col(of[s][j]);
      sf.descriptors.row(Eigen::Index(j)) = sd.row(of[s][j]);
    }
    n += of[s].size();
    segments[s].extra = {std::move(sf)};
  }
  if (log) log("SIFT: " + std::to_string(n) + " keypoints on the segments");
  return n;
}

// the scene's depth image for the free-space check, with a warning where there is none or points lie off its rays
inline DepthImage scene_depth(const Scene& sc, std::vector<std::string>& warnings) {
  std::string no_depth;
  DepthImage depth = depth_image(sc, &no_depth);
  if (!no_depth.empty()) warnings.push_back("the free-space check is off for this scene: " + no_depth);
  if (depth.outliers > 0)
    warnings.push_back(std::to_string(depth.outliers) +
                       " points lie off the camera's rays fitted to the scene; the free-space check skips them");
  return depth;
}

// the coarse and fine stage times of the segments that gave detections, each segment once
inline void add_stage_times(SceneResult& r) {
  std::map<std::size_t, std::pair<double, double>> per_segment;
  for (const Detection& d : r.detections)
    per_segment[d.segments.front()] = {d.timings.coarse_ms, d.timings.matching_ms + d.timings.grouping_ms +
                                                                d.timings.ransac_ms + d.timings.icp_ms +
                                                                d.timings.verification_ms};
  for (const auto& [s, t] : per_segment) {
    r.timings.coarse += t.first;
    r.timings.fine += t.second;
  }
}
}  // namespace internal

C2F_WORKFLOW_DECL SceneResult SceneRecognizer::recognize(const Scene& sc, const Log& log,
                                                         RecognitionExplanation* explain) const {
  SceneResult r;
  const auto t_all = internal::Clock::now();
  r.timings.load = sc.load_ms();
  auto t0 = internal::Clock::now();
  const pcl::PointCloud<PointT>::Ptr thinned = internal::thin_scene(sc, settings_.model_spacing, r.kept, log);
  const pcl::PointCloud<PointT>& scene = thinned ? *thinned : *sc.cloud().points;
  r.timings.thinning = thinned ? internal::ms_since(t0) : 0.0;
  t0 = internal::Clock::now();
  const pcl_adapter::SceneSegmentation seg = pcl_adapter::segment_scene(scene);
  r.timings.segmentation = internal::ms_since(t0);
  r.timings.segmentation_plane = seg.plane_ms;
  r.timings.segmentation_supervoxels = seg.supervoxel_ms;
  r.timings.segmentation_merge = seg.merge_ms;
  r.labels = seg.labels;
  r.support_plane = seg.plane;
  r.num_segments = seg.num_segments;
  if (log) log("segmentation: " + std::to_string(seg.num_segments) + " segments");
  // descriptors at keypoints of the segments only (none on the support plane), their supports the segments
  const pcl_adapter::CloudFeatures f =
      pcl_adapter::extract_features(scene, internal::feature_params(settings_, true), &seg.labels);
  r.timings.normals = f.normals_ms;
  r.timings.keypoints = f.keypoints_ms;
  r.timings.shot = f.descriptors_ms;
  r.num_keypoints = f.keypoints.size();
  r.dropped_descriptors = f.dropped_descriptors;
  if (log)
    log("features: " + std::to_string(f.surface.points.cols()) + " surface points, " +
        std::to_string(f.keypoints.size()) + " keypoints (" + std::to_string(f.dropped_descriptors) + " dropped)");
  t0 = internal::Clock::now();
  std::vector<SceneSegment> segments = pcl_adapter::make_segments(f, seg.labels, scene.size());
  if (sift_) {
    const auto t_sift = internal::Clock::now();
    r.num_sift_keypoints = internal::segment_sift(scene, seg.labels, segments, log);
    r.timings.sift = internal::ms_since(t_sift);
  }
  const DepthImage depth = internal::scene_depth(sc, r.warnings);  // organized scenes: for the free-space check
  if (log)
    for (const std::string& w : r.warnings) log("warning: " + w);
  const Eigen::Vector4f plane = seg.plane;  // zero without one: no check
  r.detections = rec_->recognize(segments, {}, &depth, explain, &plane);
  r.timings.recognition = internal::ms_since(t0);
  internal::add_stage_times(r);
  r.timings.total = internal::ms_since(t_all) + sc.load_ms();
  return r;
}

C2F_WORKFLOW_DECL void SceneRecognizer::write_overlay(const Scene& sc, const SceneResult& result,
                                                      const std::string& png) const {
  const pcl::PointCloud<PointT>::Ptr& scene = sc.cloud().points;
  detail::require(scene->isOrganized() && scene->height > 1, "--image needs an organized scene (width x height)");
  const DepthImage camera = depth_image(sc);
  detail::require(!camera.empty(),
                  "--image: the scene's points fix no pinhole camera (too few, or not in a camera "
                  "frame)");
  const double fx = camera.fx, cx = camera.cx, fy = camera.fy, cy = camera.cy;
  std::vector<unsigned char> rgb(std::size_t(scene->width) * scene->height * 3);
  for (unsigned v = 0; v < scene->height; ++v)
    for (unsigned u = 0; u < scene->width; ++u) {
      const auto& p = (*scene)(u, v);
      unsigned char* o = &rgb[(std::size_t(v) * scene->width + u) * 3];
      o[0] = p.r / 2, o[1] = p.g / 2, o[2] = p.b / 2;  // dimmed, so that the overlay stands out
    }
  static const unsigned char palette[6][3] = {{0, 255, 0},   {255, 64, 64}, {64, 160, 255},
                                              {255, 220, 0}, {255, 0, 255}, {0, 255, 255}};
  for (std::size_t k = 0; k < result.detections.size(); ++k) {
    const Detection& d = result.detections[k];
    const Eigen::Matrix3Xf P = transform_points(d.T_scene_model, rec_->model(d.object).points());
    for (Eigen::Index i = 0; i < P.cols(); ++i) {
      if (P(2, i) <= 0) continue;
      const long u = std::lround(fx * P(0, i) / P(2, i) + cx), v = std::lround(fy * P(1, i) / P(2, i) + cy);
      if (u < 0 || v < 0 || u >= long(scene->width) || v >= long(scene->height)) continue;
      unsigned char* o = &rgb[(std::size_t(v) * scene->width + std::size_t(u)) * 3];
      for (int c = 0; c < 3; ++c) o[c] = palette[k % 6][c];
    }
  }
  write_png(png, rgb, int(scene->width), int(scene->height));
}

C2F_WORKFLOW_DECL void write_png(const std::string& file, const std::vector<std::uint8_t>& rgb, int width, int height) {
  detail::require(width > 0 && height > 0 && rgb.size() == std::size_t(width) * std::size_t(height) * 3,
                  "write_png: the buffer does not hold ", width, " x ", height, " RGB pixels");
  std::error_code ec;
  std::filesystem::remove(file, ec);  // so that a stale file is not taken for the new one
  pcl::io::saveRgbPNGFile(file, rgb.data(), width, height);
  detail::require(std::filesystem::exists(file), "cannot write '", file, "'");
}

C2F_WORKFLOW_DECL SceneResult segment(const Scene& sc, const Log& log) {
  SceneResult r;
  const auto t0 = internal::Clock::now();
  const pcl_adapter::SceneSegmentation seg = pcl_adapter::segment_scene(*sc.cloud().points);
  r.labels = seg.labels;
  r.support_plane = seg.plane;
  r.num_segments = seg.num_segments;
  r.timings.load = sc.load_ms();
  r.timings.segmentation = internal::ms_since(t0);
  if (log)
    log("segmented '" + sc.file() + "': plane of " + std::to_string(seg.plane_inliers) + " points, " +
        std::to_string(seg.supervoxels) + " supervoxels, " + std::to_string(seg.num_segments) + " segments");
  return r;
}

C2F_WORKFLOW_DECL void write_labels(const Scene& sc, const std::vector<std::uint32_t>& labels, const std::string& out) {
  const pcl::PointCloud<PointT>& scene = *sc.cloud().points;
  detail::require(labels.size() == scene.size(), "write_labels: ", labels.size(), " labels for ", scene.size(),
                  " points");
  pcl::PointCloud<pcl::PointXYZRGBL> lab;
  lab.width = scene.width;
  lab.height = scene.height;
  lab.is_dense = scene.is_dense;
  lab.resize(scene.size());
  for (std::size_t i = 0; i < scene.size(); ++i) {
    const auto& p = scene[i];
    auto& q = lab[i];
    q.x = p.x, q.y = p.y, q.z = p.z;
    q.rgba = p.rgba;
    q.label = labels[i];
  }
  const std::string tmp = out + ".tmp";
  detail::require(pcl::io::savePCDFileBinary(tmp, lab) == 0, "cannot write '", out, "'");
  std::filesystem::rename(tmp, out);
}

C2F_WORKFLOW_DECL SegmentationScore score_segmentation(const std::vector<std::uint32_t>& truth,
                                                       const std::vector<std::uint32_t>& found,
                                                       std::uint32_t min_object_label) {
  detail::require(truth.size() == found.size(), "score_segmentation: ", truth.size(), " true labels but ", found.size(),
                  " found");
  std::map<std::uint32_t, std::size_t> tsize, fsize;
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::size_t> both;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const bool object = truth[i] >= min_object_label && truth[i] > 0;
    if (object) ++tsize[truth[i]];
    if (found[i] > 0) ++fsize[found[i]];
    if (object && found[i] > 0) ++both[{truth[i], found[i]}];
  }
  SegmentationScore s;
  s.objects = tsize.size();
  s.segments = fsize.size();
  for (const auto& [t, n] : tsize) {
    bool matched = false;
    std::size_t pieces = 0;
    for (const auto& [f, m] : fsize) {
      const auto it = both.find({t, f});
      if (it == both.end()) continue;
      const double iou = double(it->second) / double(n + m - it->second);
      if (iou >= 0.5) matched = true;
      if (double(it->second) >= 0.1 * double(n)) ++pieces;
    }
    if (matched)
      ++s.matched;
    else if (pieces >= 2)
      ++s.over;
  }
  for (const auto& [f, m] : fsize) {
    std::size_t objects = 0;
    for (const auto& [t, n] : tsize) {
      const auto it = both.find({t, f});
      if (it != both.end() && double(it->second) >= 0.1 * double(n) && double(it->second) >= 0.1 * double(m)) ++objects;
    }
    if (objects >= 2) ++s.under;
  }
  return s;
}

}  // namespace c2f::workflow

#undef C2F_WORKFLOW_DECL
