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

#include "c2f/bop/dataset.hpp"
#include "c2f/bop/metrics.hpp"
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
  if (j.is_object() && j.contains("scene") && j["scene"].is_string())
    return fs::path(j["scene"].get<std::string>()).stem().string();
  return fs::path(file).stem().string();
}

/// Model points of a mesh (1000 samples of its surface) or of a point model (its vertices), read once per file,
/// in the file's units.
const std::vector<Eigen::Vector3f>& mesh_points(const std::string& file) {
  static std::mutex m;
  static std::map<std::string, std::vector<Eigen::Vector3f>> cache;
  std::lock_guard<std::mutex> lock(m);
  auto it = cache.find(file);
  if (it == cache.end()) {
    const synth::Mesh mesh =
        fs::path(file).extension() == ".obj" ? synth::load_obj(file, "m") : synth::load_ply(file, "m", false);
    it = cache.emplace(file, mesh.faces.empty() ? mesh.vertices : synth::sample_surface(mesh, 1000, 3)).first;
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

namespace {
/// The ground truth's symmetry of an object: a turn order (-1: revolution, 0: none, 2-360: discrete) and the
/// centre of its axis, three finite numbers.
void read_symmetry(const json& sym, GtObject& g, const std::string& file) {
  detail::require(sym.is_object(), "'", file, "': \"symmetry\" of '", g.object, "' must be an object");
  if (sym.contains("order")) {
    const json& o = sym["order"];
    detail::require(o.is_number_integer() && o.get<long long>() >= -1 && o.get<long long>() <= 360, "'", file,
                    "': symmetry order of '", g.object, "' must be -1 (revolution), 0 (none) or 2-360, got ",
                    o.dump().substr(0, 40));
    g.symmetry_order = o.get<int>();
  }
  if (sym.contains("centre")) {
    const json& c = sym["centre"];
    detail::require(c.is_array() && c.size() == 3, "'", file, "': symmetry centre of '", g.object,
                    "' must be 3 numbers");
    for (std::size_t k = 0; k < 3; ++k) {
      detail::require(c[k].is_number() && std::isfinite(c[k].get<double>()), "'", file, "': symmetry centre of '",
                      g.object, "' holds a value that is not a finite number");
      g.symmetry_centre[Eigen::Index(k)] = c[k].get<double>();
    }
  }
}

/// j[key], an array of objects (the entries of a ground-truth or detections file). `hint` ends the message.
const json& entries(const json& j, const char* key, const std::string& file, const char* hint) {
  detail::require(j.is_object() && j.contains(key) && j[key].is_array(), "'", file, "': no \"", key, "\" array (", hint,
                  ")");
  for (const json& o : j[key])
    detail::require(o.is_object(), "'", file, "': an entry of \"", key, "\" is not an object");
  return j[key];
}

/// Runs `read`, turning the JSON library's type errors (a string where a number belongs, say) into
/// c2f::invalid_argument naming the file.
template <class Read>
auto naming_file(const std::string& file, Read read) {
  try {
    return read();
  } catch (const json::exception& e) {
    detail::throw_invalid("'", file, "': ", e.what());
  }
}
}  // namespace

GtScene load_ground_truth(const std::string& file) {
  const json j = read_json(file);
  return naming_file(file, [&] {
    GtScene s;
    s.scene = scene_stem(j, file);
    for (const json& o : entries(j, "objects", file, "ground truth")) {
      GtObject g;
      std::tie(g.object, g.T_scene_model) = named_pose(o, file, "an object");
      if (o.contains("visible_fraction")) {
        g.visible_fraction = o["visible_fraction"].get<double>();
        detail::require(g.visible_fraction >= 0 && g.visible_fraction <= 1, "'", file, "': visible_fraction of '",
                        g.object, "' must be in [0, 1]");
      }
      if (o.contains("symmetry")) read_symmetry(o["symmetry"], g, file);
      if (o.contains("mesh")) {
        const fs::path mesh = fs::path(file).parent_path() / o["mesh"].get<std::string>();
        if (fs::exists(mesh)) g.mesh = mesh.lexically_normal().string();
      }
      s.objects.push_back(g);
    }
    return s;
  });
}

DetScene load_detections(const std::string& file) {
  const json j = read_json(file);
  return naming_file(file, [&] {
    DetScene s;
    s.scene = scene_stem(j, file);
    for (const json& o : entries(j, "detections", file, "c2f recognize --out writes one")) {
      DetObject d;
      std::tie(d.object, d.T_scene_model) = named_pose(o, file, "a detection");
      d.score = o.value("score", 0.0);
      detail::require(std::isfinite(d.score), "'", file, "': the score of '", d.object, "' is not finite");
      s.detections.push_back(d);
    }
    return s;
  });
}

namespace {
// the model's points in metres (empty without a mesh)
Eigen::Matrix3Xd model_points(const GtObject& gt) {
  if (gt.mesh.empty()) return {};
  const auto& pts = mesh_points(gt.mesh);
  Eigen::Matrix3Xd P(3, Eigen::Index(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) P.col(Eigen::Index(i)) = gt.mesh_scale * pts[i].cast<double>();
  return P;
}
}  // namespace

PoseErrors pose_errors(const Eigen::Matrix4d& T_det, const GtObject& gt_in, bool use_symmetry) {
  GtObject gt = gt_in;
  if (use_symmetry && !gt.symmetries.empty()) {  // the symmetric truth nearest the estimate (MSSD, else angle)
    const Eigen::Matrix3Xd P = model_points(gt);
    double best = std::numeric_limits<double>::infinity();
    Eigen::Matrix4d best_T = gt.T_scene_model;
    std::vector<Eigen::Matrix4d> all{Eigen::Matrix4d::Identity()};
    all.insert(all.end(), gt.symmetries.begin(), gt.symmetries.end());
    for (const auto& S : all) {
      const Eigen::Matrix4d T = gt.T_scene_model * S;
      const double c =
          P.cols() ? bop::mssd(T_det, T, P, {Eigen::Matrix4d::Identity()})
                   : Eigen::AngleAxisd(T_det.topLeftCorner<3, 3>().transpose() * T.topLeftCorner<3, 3>()).angle();
      if (c < best) best = c, best_T = T;
    }
    gt.T_scene_model = best_T;
    gt.symmetry_order = 0;
  }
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
    const Eigen::Matrix3Xd P = model_points(gt_in);
    e.add = bop::add(T_det, gt.T_scene_model, P);
    e.adds = bop::adi(T_det, gt.T_scene_model, P);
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

bool is_bop_scenes(const std::string& path) {
  if (!fs::is_directory(path)) return false;
  if (fs::is_regular_file(fs::path(path) / "scene_gt.json") && bop::is_scene_dir(path)) return true;
  for (const auto& e : fs::directory_iterator(path))
    if (e.is_directory() && bop::is_scene_dir(e.path().string()) && fs::is_regular_file(e.path() / "scene_gt.json"))
      return true;
  return false;
}

namespace {
std::string image_name(int scene_id, int im_id) {
  char b[32];
  std::snprintf(b, sizeof b, "%06d_%06d", scene_id, im_id);
  return b;
}
// the width of a PNG (its IHDR chunk), or 0 when the file is not one
int png_width(const std::string& file) {
  std::ifstream in(file, std::ios::binary);
  unsigned char h[24] = {};
  in.read(reinterpret_cast<char*>(h), 24);
  if (!in || h[1] != 'P' || h[2] != 'N' || h[3] != 'G') return 0;
  return int((unsigned(h[16]) << 24) | (unsigned(h[17]) << 16) | (unsigned(h[18]) << 8) | unsigned(h[19]));
}
}  // namespace

std::vector<GtScene> load_bop_ground_truth(const std::string& scenes, std::string models_dir) {
  const std::vector<std::string> dirs = bop::scene_dirs(scenes);
  if (models_dir.empty()) models_dir = (fs::path(dirs.front()).parent_path().parent_path() / "models").string();
  detail::require(bop::is_models_dir(models_dir), "evaluate: no BOP models folder (models_info.json) at '", models_dir,
                  "' (give --models)");
  const auto info = bop::read_models_info((fs::path(models_dir) / "models_info.json").string());
  std::vector<GtScene> out;
  for (const std::string& d : dirs) {
    const int sid = bop::scene_id(d);
    const auto gt = bop::read_scene_gt((fs::path(d) / "scene_gt.json").string());
    const auto cams = bop::read_scene_camera((fs::path(d) / "scene_camera.json").string());
    for (const auto& [im, instances] : gt) {
      GtScene g;
      g.scene = image_name(sid, im);
      if (const auto c = cams.find(im); c != cams.end()) {
        g.has_camera = true;
        g.K << c->second.fx, 0, c->second.cx, 0, c->second.fy, c->second.cy, 0, 0, 1;
        const std::string depth = bop::image_file(d, "depth", im);
        if (const int w = depth.empty() ? 0 : png_width(depth); w > 0) g.width = w;
      }
      for (const auto& inst : instances) {
        GtObject o;
        o.obj_id = inst.obj_id;
        o.object = bop::object_name(inst.obj_id);
        o.T_scene_model = inst.T_scene_model;
        const auto it = info.find(inst.obj_id);
        detail::require(it != info.end(), "evaluate: '", d, "' image ", im, " annotates object ", inst.obj_id,
                        ", which models_info.json does not list");
        o.diameter = it->second.diameter;
        std::vector<Eigen::Vector3d> axes, offsets;
        for (const auto& c : it->second.symmetries_continuous) axes.push_back(c.axis), offsets.push_back(c.offset);
        o.symmetries = bop::symmetry_transformations(it->second.symmetries_discrete, axes, offsets);
        o.symmetries.erase(o.symmetries.begin());  // the identity
        const fs::path mesh = fs::path(models_dir) / (o.object + ".ply");
        if (fs::exists(mesh)) o.mesh = mesh.string(), o.mesh_scale = 1e-3;
        g.objects.push_back(std::move(o));
      }
      out.push_back(std::move(g));
    }
  }
  return out;
}

std::vector<DetScene> load_bop_results(const std::string& csv) {
  std::map<std::string, DetScene> by;
  for (const bop::Result& r : bop::read_results_csv(csv)) {
    DetScene& s = by[image_name(r.scene_id, r.im_id)];
    s.scene = image_name(r.scene_id, r.im_id);
    s.detections.push_back({bop::object_name(r.obj_id), r.T_scene_model, r.score, r.time});
  }
  std::vector<DetScene> out;
  for (auto& [name, s] : by) out.push_back(std::move(s));
  return out;
}

BopScores bop_scores(const std::vector<GtScene>& truth, const std::vector<DetScene>& detections) {
  BopScores out;
  std::map<std::string, const DetScene*> by;
  for (const DetScene& d : detections) by[d.scene] = &d;
  const std::vector<double> th = bop::recall_thresholds();
  std::vector<std::size_t> mssd_hits(th.size(), 0), mspd_hits(th.size(), 0);
  std::size_t add_hits = 0, timed = 0;
  double time_sum = 0;
  for (const DetScene& d : detections)
    if (!d.detections.empty() && d.detections.front().time >= 0) time_sum += d.detections.front().time, ++timed;
  out.mean_time = timed ? time_sum / double(timed) : -1.0;
  for (const GtScene& g : truth) {
    out.instances += g.objects.size();
    const auto it = by.find(g.scene);
    if (it == by.end()) continue;
    std::map<std::string, std::vector<std::size_t>> instances_of;
    for (std::size_t i = 0; i < g.objects.size(); ++i) instances_of[g.objects[i].object].push_back(i);
    for (const auto& [object, inst] : instances_of) {
      std::vector<DetObject> est;
      for (const DetObject& e : it->second->detections)
        if (e.object == object) est.push_back(e);
      std::stable_sort(est.begin(), est.end(),
                       [](const DetObject& a, const DetObject& b) { return a.score > b.score; });
      if (est.size() > inst.size()) est.resize(inst.size());  // BOP: the n best, n = annotated instances
      out.estimates += est.size();
      const GtObject& first = g.objects[inst.front()];
      const Eigen::Matrix3Xd P = model_points(first);
      detail::require(P.cols() > 0 && first.diameter > 0, "evaluate: the BOP recalls need the model and diameter of '",
                      object, "'");
      std::vector<Eigen::Matrix4d> syms{Eigen::Matrix4d::Identity()};
      syms.insert(syms.end(), first.symmetries.begin(), first.symmetries.end());
      std::vector<std::vector<double>> e_mssd, e_mspd, e_add;
      for (const DetObject& e : est) {
        std::vector<double> a, b, c;
        for (std::size_t i : inst) {
          const Eigen::Matrix4d& Tg = g.objects[i].T_scene_model;
          a.push_back(bop::mssd(e.T_scene_model, Tg, P, syms) / first.diameter);
          b.push_back(g.has_camera ? bop::mspd(e.T_scene_model, Tg, g.K, P, syms) * 640.0 / double(g.width)
                                   : std::numeric_limits<double>::infinity());
          c.push_back((first.symmetries.empty() ? bop::add(e.T_scene_model, Tg, P) : bop::adi(e.T_scene_model, Tg, P)) /
                      first.diameter);
        }
        e_mssd.push_back(a), e_mspd.push_back(b), e_add.push_back(c);
      }
      for (std::size_t t = 0; t < th.size(); ++t) {
        mssd_hits[t] += bop::matched_instances(e_mssd, inst.size(), th[t]);
        mspd_hits[t] += bop::matched_instances(e_mspd, inst.size(), 100.0 * th[t]);  // 5 ... 50 px
      }
      add_hits += bop::matched_instances(e_add, inst.size(), 0.1);
    }
  }
  if (out.instances == 0) return out;
  for (std::size_t t = 0; t < th.size(); ++t) {
    out.ar_mssd += double(mssd_hits[t]) / double(out.instances) / double(th.size());
    out.ar_mspd += double(mspd_hits[t]) / double(out.instances) / double(th.size());
  }
  out.ar = 0.5 * (out.ar_mssd + out.ar_mspd);
  out.add_recall = double(add_hits) / double(out.instances);
  return out;
}

std::string bop_report_text(const BopScores& s) {
  char b[512];
  std::snprintf(b, sizeof b,
                "BOP (%zu instances, %zu estimates scored): AR_MSSD %.3f  AR_MSPD %.3f  AR %.3f (the mean of MSSD and "
                "MSPD; VSD not computed)  ADD(-S) < 0.1d %.3f  time %.2f s per image\n",
                s.instances, s.estimates, s.ar_mssd, s.ar_mspd, s.ar, s.add_recall, s.mean_time);
  return b;
}

}  // namespace c2f::eval
