// `c2f evaluate` (see evaluate.hpp).
#include "evaluate.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <tuple>
#include <utility>

#include "c2f/core/error.hpp"
#include "c2f/search/indexed_cloud.hpp"
#include "mesh.hpp"

namespace c2f::eval {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
json read_json(const std::string& file) {
  std::ifstream in(file);
  detail::require(bool(in), "cannot read '", file, "': no such file or unreadable");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    detail::throw_invalid("'", file, "' is not valid JSON: ", e.what());
  }
}

Eigen::Matrix4d matrix16(const json& j, const std::string& file, const char* what) {
  detail::require(j.is_array() && j.size() == 16, "'", file, "': ", what, " must be 16 numbers (row-major 4x4)");
  Eigen::Matrix4d T;
  for (int i = 0; i < 16; ++i) {
    detail::require(j[std::size_t(i)].is_number(), "'", file, "': ", what, " holds a non-number");
    T(i / 4, i % 4) = j[std::size_t(i)].get<double>();
  }
  detail::require(T.allFinite(), "'", file, "': ", what, " is not finite");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  detail::require((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-3 && R.determinant() > 0, "'", file,
                  "': ", what, " is not a rigid transform");
  return T;
}

/// The name and pose of one entry of "objects" or "detections".
std::pair<std::string, Eigen::Matrix4d> named_pose(const json& o, const std::string& file, const char* what) {
  detail::require(o.contains("object") && o["object"].is_string(), "'", file, "': ", what, " without \"object\" name");
  std::string name = o["object"].get<std::string>();
  detail::require(o.contains("T_scene_model"), "'", file, "': ", what, " '", name, "' has no T_scene_model");
  return {name, matrix16(o["T_scene_model"], file, "T_scene_model")};
}

std::string scene_stem(const json& j, const std::string& file) {
  if (j.contains("scene") && j["scene"].is_string()) return fs::path(j["scene"].get<std::string>()).stem().string();
  return fs::path(file).stem().string();
}

/// Model points of a mesh, read once per file.
const std::vector<Eigen::Vector3f>& mesh_points(const std::string& file) {
  static std::mutex m;
  static std::map<std::string, std::vector<Eigen::Vector3f>> cache;
  std::lock_guard<std::mutex> lock(m);
  auto it = cache.find(file);
  if (it == cache.end()) {
    const synth::Mesh mesh =
        fs::path(file).extension() == ".obj" ? synth::load_obj(file, "m") : synth::load_ply(file, "m");
    it = cache.emplace(file, synth::sample_surface(mesh, 1000, 3)).first;
  }
  return it->second;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}
}  // namespace

std::vector<std::string> json_files(const std::string& path, const char* option) {
  std::vector<std::string> files;
  if (fs::is_directory(path)) {
    for (const auto& e : fs::directory_iterator(path))
      if (e.is_regular_file() && e.path().extension() == ".json") files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    detail::require(!files.empty(), option, " '", path, "': the folder holds no .json file");
  } else {
    detail::require(fs::is_regular_file(path), option, " '", path, "': no such file or directory");
    files.push_back(path);
  }
  return files;
}

GtScene load_ground_truth(const std::string& file) {
  const json j = read_json(file);
  GtScene s;
  s.scene = scene_stem(j, file);
  detail::require(j.contains("objects") && j["objects"].is_array(), "'", file,
                  "': no \"objects\" array (ground truth)");
  for (const json& o : j["objects"]) {
    GtObject g;
    std::tie(g.object, g.T_scene_model) = named_pose(o, file, "an object");
    if (o.contains("visible_fraction")) g.visible_fraction = o["visible_fraction"].get<double>();
    if (o.contains("symmetry")) {
      g.symmetry_order = o["symmetry"].value("order", 0);
      if (o["symmetry"].contains("centre"))
        for (int k = 0; k < 3; ++k) g.symmetry_centre[k] = o["symmetry"]["centre"][std::size_t(k)].get<double>();
    }
    if (o.contains("mesh")) {
      const fs::path mesh = fs::path(file).parent_path() / o["mesh"].get<std::string>();
      if (fs::exists(mesh)) g.mesh = mesh.lexically_normal().string();
    }
    s.objects.push_back(g);
  }
  return s;
}

DetScene load_detections(const std::string& file) {
  const json j = read_json(file);
  DetScene s;
  s.scene = scene_stem(j, file);
  detail::require(j.contains("detections") && j["detections"].is_array(), "'", file,
                  "': no \"detections\" array (c2f recognize --out writes one)");
  for (const json& o : j["detections"]) {
    DetObject d;
    std::tie(d.object, d.T_scene_model) = named_pose(o, file, "a detection");
    d.score = o.value("score", 0.0);
    s.detections.push_back(d);
  }
  return s;
}

PoseErrors pose_errors(const Eigen::Matrix4d& T_det, const GtObject& gt, bool use_symmetry) {
  const Eigen::Matrix3d Rd = T_det.topLeftCorner<3, 3>(), Rg = gt.T_scene_model.topLeftCorner<3, 3>();
  // the symmetry turn S(theta) about the model's z axis through c that brings the truth closest
  double theta = 0;
  const int order = use_symmetry ? gt.symmetry_order : 0;
  const Eigen::Matrix3d Q = Rd.transpose() * Rg;  // maximise trace(Q Rz(theta))
  auto trace_at = [&](double t) {
    return (Q * Eigen::AngleAxisd(t, Eigen::Vector3d::UnitZ()).toRotationMatrix()).trace();
  };
  if (order == -1) {
    theta = std::atan2(Q(0, 1) - Q(1, 0), Q(0, 0) + Q(1, 1));
  } else if (order > 1) {
    double best = trace_at(0);
    for (int k = 1; k < order; ++k)
      if (trace_at(2 * M_PI * k / order) > best) {
        best = trace_at(2 * M_PI * k / order);
        theta = 2 * M_PI * k / order;
      }
  }
  Eigen::Matrix4d S = Eigen::Matrix4d::Identity();
  S.topLeftCorner<3, 3>() = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  S.topRightCorner<3, 1>() = gt.symmetry_centre - S.topLeftCorner<3, 3>() * gt.symmetry_centre;
  const Eigen::Matrix4d Tg = gt.T_scene_model * S;
  PoseErrors e;
  const Eigen::Vector3d dt = T_det.topRightCorner<3, 1>() - Tg.topRightCorner<3, 1>();
  e.translation = dt.norm();
  e.translation_axes = dt.cwiseAbs();
  const Eigen::AngleAxisd aa(Rd * Tg.topLeftCorner<3, 3>().transpose());
  e.rotation_deg = std::abs(aa.angle()) * 180.0 / M_PI;
  e.rotation_axes = (aa.angle() * aa.axis()).cwiseAbs() * 180.0 / M_PI;
  if (!gt.mesh.empty()) {
    const auto& pts = mesh_points(gt.mesh);
    Eigen::Matrix3Xf moved(3, Eigen::Index(pts.size()));
    double add = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3d p = pts[i].cast<double>();
      const Eigen::Vector3d a = (T_det * p.homogeneous()).head<3>(), b = (gt.T_scene_model * p.homogeneous()).head<3>();
      add += (a - b).norm();
      moved.col(Eigen::Index(i)) = b.cast<float>();
    }
    e.add = add / double(pts.size());
    const IndexedCloud<> truth(moved);
    double adds = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3f a = (T_det * pts[i].cast<double>().homogeneous()).head<3>().cast<float>();
      std::size_t idx = 0;
      float sq = 0;
      truth.index().knn_search(a.data(), 1, &idx, &sq);
      adds += std::sqrt(double(sq));
    }
    e.adds = adds / double(pts.size());
  }
  return e;
}

EvalResult evaluate(const std::vector<GtScene>& truth, const std::vector<DetScene>& detections, const EvalParams& p) {
  EvalResult r;
  std::map<std::string, const DetScene*> by_name;
  for (const DetScene& d : detections) by_name[d.scene] = &d;
  std::map<std::string, bool> used;
  for (const GtScene& g : truth) {
    ++r.scenes;
    const auto it = by_name.find(g.scene);
    std::vector<DetObject> dets;
    if (it == by_name.end())
      r.unmatched_scenes.push_back(g.scene + " (no detections file)");
    else {
      dets = it->second->detections;
      used[g.scene] = true;
    }
    std::stable_sort(dets.begin(), dets.end(),
                     [](const DetObject& a, const DetObject& b) { return a.score > b.score; });
    std::vector<bool> taken(g.objects.size(), false);
    for (const DetObject& d : dets) {
      std::ptrdiff_t best = -1;
      PoseErrors best_e;
      double best_cost = std::numeric_limits<double>::infinity();
      std::string why = "no such object in the scene";
      double closest = std::numeric_limits<double>::infinity();
      double closest_taken = std::numeric_limits<double>::infinity();
      PoseErrors taken_e;  // errors to the nearest instance already matched
      const auto within = [&](const PoseErrors& e) {
        return e.translation <= p.max_translation && e.rotation_deg <= p.max_rotation_deg;
      };
      for (std::size_t i = 0; i < g.objects.size(); ++i) {
        if (g.objects[i].object != d.object) continue;
        const PoseErrors e = pose_errors(d.T_scene_model, g.objects[i], p.symmetry);
        const double c = e.translation / p.max_translation + e.rotation_deg / p.max_rotation_deg;
        if (taken[i]) {  // a duplicate of its match, or this object somewhere it is not
          if (c < closest_taken) closest_taken = c, taken_e = e;
          continue;
        }
        if (c < closest) {  // the reason names the closest free instance
          closest = c;
          char buf[96];
          std::snprintf(buf, sizeof buf, "pose off by %.1f mm / %.1f deg", e.translation * 1e3, e.rotation_deg);
          why = buf;
        }
        if (within(e) && c < best_cost) {
          best_cost = c;
          best = std::ptrdiff_t(i);
          best_e = e;
        }
      }
      if (!std::isfinite(closest) && std::isfinite(closest_taken)) {  // every instance of it already matched
        if (within(taken_e)) {
          why = "a second detection of an instance already matched";
        } else {
          char buf[128];
          std::snprintf(buf, sizeof buf, "off every instance: the nearest, already matched, by %.1f mm / %.1f deg",
                        taken_e.translation * 1e3, taken_e.rotation_deg);
          why = buf;
        }
      }
      if (best < 0) {
        ++r.fp;
        r.false_positives.push_back(g.scene + ": " + d.object + " (" + why + ")");
        continue;
      }
      taken[std::size_t(best)] = true;
      if (g.objects[std::size_t(best)].visible_fraction < p.min_visible) {
        ++r.ignored;
        continue;
      }
      ++r.tp;
      r.matches.push_back({g.scene, d.object, best_e, d.score});
    }
    for (std::size_t i = 0; i < g.objects.size(); ++i) {
      if (taken[i]) continue;
      if (g.objects[i].visible_fraction < p.min_visible) {
        ++r.ignored;
        continue;
      }
      ++r.fn;
      char buf[64];
      std::snprintf(buf, sizeof buf, " (visible %.0f%%)", 100 * g.objects[i].visible_fraction);
      r.false_negatives.push_back(g.scene + ": " + g.objects[i].object + buf);
    }
  }
  for (const DetScene& d : detections)
    if (!used.count(d.scene)) r.unmatched_scenes.push_back(d.scene + " (detections without ground truth, not counted)");
  r.recall = r.tp + r.fn ? double(r.tp) / double(r.tp + r.fn) : 0.0;
  r.precision = r.tp + r.fp ? double(r.tp) / double(r.tp + r.fp) : 0.0;
  r.f1 = r.recall + r.precision > 0 ? 2 * r.recall * r.precision / (r.recall + r.precision) : 0.0;
  return r;
}

double EvalResult::mean(double PoseErrors::*field) const {
  double s = 0;
  std::size_t n = 0;
  for (const Match& m : matches)
    if (std::isfinite(m.errors.*field)) {
      s += m.errors.*field;
      ++n;
    }
  return n ? s / double(n) : std::numeric_limits<double>::quiet_NaN();
}
double EvalResult::median(double PoseErrors::*field) const {
  std::vector<double> v;
  for (const Match& m : matches)
    if (std::isfinite(m.errors.*field)) v.push_back(m.errors.*field);
  return median_of(v);
}
std::array<std::vector<double>, 3> EvalResult::translation_axes_mm() const {
  std::array<std::vector<double>, 3> a;
  for (const Match& m : matches)
    for (int k = 0; k < 3; ++k) a[std::size_t(k)].push_back(1e3 * m.errors.translation_axes[k]);
  return a;
}
std::array<std::vector<double>, 3> EvalResult::rotation_axes_deg() const {
  std::array<std::vector<double>, 3> a;
  for (const Match& m : matches)
    for (int k = 0; k < 3; ++k) a[std::size_t(k)].push_back(m.errors.rotation_axes[k]);
  return a;
}

std::string report_text(const EvalResult& r, const EvalParams& p) {
  std::ostringstream o;
  char b[256];
  std::snprintf(b, sizeof b, "Table 1 (%zu scenes; a detection is correct within %.0f mm and %.1f deg%s)\n", r.scenes,
                p.max_translation * 1e3, p.max_rotation_deg, p.symmetry ? ", up to symmetry" : "");
  o << b;
  o << "  TP     FP     FN     recall    precision   F1\n";
  std::snprintf(b, sizeof b, "  %-6zu %-6zu %-6zu %6.2f%%   %6.2f%%     %.4f\n", r.tp, r.fp, r.fn, 100 * r.recall,
                100 * r.precision, r.f1);
  o << b;
  if (r.ignored) o << "  (" << r.ignored << " instances seen less than " << p.min_visible << " not counted)\n";
  std::snprintf(b, sizeof b,
                "pose errors of the true positives: translation mean %.2f mm, median %.2f mm; rotation mean %.2f deg, "
                "median %.2f deg\n",
                1e3 * r.mean(&PoseErrors::translation), 1e3 * r.median(&PoseErrors::translation),
                r.mean(&PoseErrors::rotation_deg), r.median(&PoseErrors::rotation_deg));
  o << b;
  const auto ta = r.translation_axes_mm(), ra = r.rotation_axes_deg();
  auto mean_of = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? std::numeric_limits<double>::quiet_NaN() : s / double(v.size());
  };
  std::snprintf(b, sizeof b,
                "per axis (camera frame, Fig. 4), mean |error|: translation x %.2f y %.2f z %.2f mm; rotation x %.2f y "
                "%.2f z %.2f deg\n",
                mean_of(ta[0]), mean_of(ta[1]), mean_of(ta[2]), mean_of(ra[0]), mean_of(ra[1]), mean_of(ra[2]));
  o << b;
  if (std::isfinite(r.mean(&PoseErrors::adds))) {
    std::snprintf(b, sizeof b,
                  "ADD-S mean %.2f mm, median %.2f mm; ADD mean %.2f mm (symmetric objects make ADD large)\n",
                  1e3 * r.mean(&PoseErrors::adds), 1e3 * r.median(&PoseErrors::adds), 1e3 * r.mean(&PoseErrors::add));
    o << b;
  }
  for (const std::string& s : r.false_positives) o << "  false positive: " << s << '\n';
  for (const std::string& s : r.false_negatives) o << "  missed: " << s << '\n';
  for (const std::string& s : r.unmatched_scenes) o << "  note: " << s << '\n';
  return o.str();
}

std::string report_json(const EvalResult& r, const EvalParams& p) {
  auto num = [](double x) { return std::isfinite(x) ? json(x) : json(nullptr); };
  nlohmann::ordered_json j;
  j["thresholds"] = {{"translation_m", p.max_translation},
                     {"rotation_deg", p.max_rotation_deg},
                     {"min_visible", p.min_visible},
                     {"symmetry", p.symmetry}};
  j["scenes"] = r.scenes;
  j["tp"] = r.tp;
  j["fp"] = r.fp;
  j["fn"] = r.fn;
  j["ignored"] = r.ignored;
  j["recall"] = r.recall;
  j["precision"] = r.precision;
  j["f1"] = r.f1;
  j["translation_m"] = {{"mean", num(r.mean(&PoseErrors::translation))},
                        {"median", num(r.median(&PoseErrors::translation))}};
  j["rotation_deg"] = {{"mean", num(r.mean(&PoseErrors::rotation_deg))},
                       {"median", num(r.median(&PoseErrors::rotation_deg))}};
  j["adds_m"] = {{"mean", num(r.mean(&PoseErrors::adds))}, {"median", num(r.median(&PoseErrors::adds))}};
  nlohmann::ordered_json m = nlohmann::ordered_json::array();
  for (const Match& x : r.matches)
    m.push_back(
        {{"scene", x.scene},
         {"object", x.object},
         {"score", x.score},
         {"translation_m", x.errors.translation},
         {"rotation_deg", x.errors.rotation_deg},
         {"translation_axes_m",
          {x.errors.translation_axes.x(), x.errors.translation_axes.y(), x.errors.translation_axes.z()}},
         {"rotation_axes_deg", {x.errors.rotation_axes.x(), x.errors.rotation_axes.y(), x.errors.rotation_axes.z()}},
         {"adds_m", num(x.errors.adds)}});
  j["true_positives"] = m;
  j["false_positives"] = r.false_positives;
  j["false_negatives"] = r.false_negatives;
  j["notes"] = r.unmatched_scenes;
  return j.dump(2) + "\n";
}

}  // namespace c2f::eval
