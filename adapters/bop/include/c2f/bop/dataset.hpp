#pragma once
/// @file
/// Data sets in the BOP layout (Hodan et al., the BOP benchmark for 6D object pose estimation; the layout
/// of LM, LM-O, YCB-V, T-LESS, TUD-L, IC-BIN, HB, ITODD), as the BOP toolkit (bop_toolkit_lib/inout.py)
/// reads them:
///   models/models_info.json            per object id: diameter [mm], extents, symmetries_discrete
///                                      (4x4 row-major, mm), symmetries_continuous (axis, offset [mm])
///   models/obj_NNNNNN.ply              the model, millimetres
///   SPLIT/SCENE/scene_camera.json      per image id: cam_K (3x3 row-major), depth_scale (depth [mm] =
///                                      PNG value x depth_scale)
///   SPLIT/SCENE/scene_gt.json          per image id: [{obj_id, cam_R_m2c (row-major), cam_t_m2c [mm]}]
///   SPLIT/SCENE/{rgb,gray,depth}/IMAGE.{png,jpg,tif}
/// and the results format of the challenges: a CSV `scene_id,im_id,obj_id,score,R,t,time` with R row-major
/// (9 numbers), t in mm (3 numbers), space-separated, time in seconds per image (the same on every row of
/// an image). Poses here are in metres: T_scene_model maps model coordinates [m] into the camera frame.
/// Needs nlohmann_json (target c2f::bop).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "c2f/core/error.hpp"

namespace c2f::bop {

/// A continuous symmetry of a model: rotations about `axis` through `offset` (model frame, [m]).
struct ContinuousSymmetry {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
};

/// One entry of models_info.json, in metres.
struct ModelInfo {
  int id = 0;
  std::string name;   ///< "obj_NNNNNN" (models_info.json has no names; some copies add a "name" key, kept in `label`)
  std::string label;  ///< the optional "name" of models_info.json (e.g. YCB-V's "009_gelatin_box"), else empty
  double diameter = 0.0;                                                          ///< [m]
  Eigen::Vector3d min = Eigen::Vector3d::Zero(), size = Eigen::Vector3d::Zero();  ///< bounding box [m]
  std::vector<Eigen::Matrix4d> symmetries_discrete;                               ///< T_model_model, [m]
  std::vector<ContinuousSymmetry> symmetries_continuous;
};

/// "obj_000008" for 8.
inline std::string object_name(int id) {
  std::ostringstream os;
  os << "obj_" << std::string(6 - std::min<std::size_t>(6, std::to_string(id).size()), '0') << id;
  return os.str();
}

/// The object id of a name "obj_NNNNNN" or "NNNNNN"; nullopt for any other name.
inline std::optional<int> object_id(const std::string& name) {
  std::string digits = name.rfind("obj_", 0) == 0 ? name.substr(4) : name;
  if (digits.empty() || digits.size() > 9 || !std::all_of(digits.begin(), digits.end(), ::isdigit)) return std::nullopt;
  return std::stoi(digits);
}

namespace detail {
inline nlohmann::json read_json(const std::string& file, const char* fn) {
  std::ifstream in(file);
  ::c2f::detail::require(bool(in), fn, "cannot read '", file, "': no such file or unreadable");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    ::c2f::detail::throw_invalid(fn, "'", file, "' is not valid JSON: ", e.what());
  }
}
/// `n` finite numbers of j[key].
inline std::vector<double> numbers(const nlohmann::json& j, const char* key, std::size_t n, const std::string& where,
                                   const char* fn) {
  ::c2f::detail::require(j.is_object() && j.contains(key) && j[key].is_array() && j[key].size() == n, fn, where, ": '",
                         key, "' must be an array of ", n, " numbers");
  std::vector<double> out;
  for (const auto& x : j[key]) {
    ::c2f::detail::require(x.is_number() && std::isfinite(x.get<double>()), fn, where, ": '", key,
                           "' holds a value that is not a finite number");
    out.push_back(x.get<double>());
  }
  return out;
}
inline int image_id(const std::string& key, const std::string& file, const char* fn) {
  const auto id = object_id(key);
  ::c2f::detail::require(id.has_value(), fn, "'", file, "': key '", key, "' is not an image id");
  return *id;
}
inline Eigen::Matrix3d rotation(const std::vector<double>& r, const std::string& where, const char* fn) {
  Eigen::Matrix3d R;
  for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = r[std::size_t(i)];
  ::c2f::detail::require((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-3 && R.determinant() > 0, fn,
                         where, ": the rotation is not orthonormal");
  return R;
}
}  // namespace detail

/// Reads models_info.json. @throws c2f::invalid_argument on a missing file, bad JSON or a malformed entry
inline std::map<int, ModelInfo> read_models_info(const std::string& file) {
  const char* fn = "bop::read_models_info: ";
  const nlohmann::json j = detail::read_json(file, fn);
  ::c2f::detail::require(j.is_object(), fn, "'", file, "' must hold an object keyed by object id");
  std::map<int, ModelInfo> out;
  for (const auto& [key, e] : j.items()) {
    ModelInfo m;
    m.id = detail::image_id(key, file, fn);
    m.name = object_name(m.id);
    const std::string where = "'" + file + "' object " + key;
    ::c2f::detail::require(
        e.is_object() && e.contains("diameter") && e["diameter"].is_number() && e["diameter"].get<double>() > 0, fn,
        where, ": needs a positive 'diameter'");
    m.diameter = e["diameter"].get<double>() * 1e-3;
    if (e.contains("name") && e["name"].is_string()) m.label = e["name"].get<std::string>();
    if (e.contains("min_x"))
      for (int a = 0; a < 3; ++a) {
        const char* mins[] = {"min_x", "min_y", "min_z"};
        const char* sizes[] = {"size_x", "size_y", "size_z"};
        if (e.contains(mins[a]) && e[mins[a]].is_number()) m.min(a) = e[mins[a]].get<double>() * 1e-3;
        if (e.contains(sizes[a]) && e[sizes[a]].is_number()) m.size(a) = e[sizes[a]].get<double>() * 1e-3;
      }
    if (e.contains("symmetries_discrete")) {
      ::c2f::detail::require(e["symmetries_discrete"].is_array() && e["symmetries_discrete"].size() <= 1000, fn, where,
                             ": 'symmetries_discrete' must be an array of at most 1000 transforms");
      for (const auto& s : e["symmetries_discrete"]) {
        nlohmann::json wrap{{"T", s}};
        const std::vector<double> v = detail::numbers(wrap, "T", 16, where + " symmetries_discrete", fn);
        Eigen::Matrix4d T;
        for (int i = 0; i < 16; ++i) T(i / 4, i % 4) = v[std::size_t(i)];
        detail::rotation({v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]}, where + " symmetries_discrete", fn);
        T.topRightCorner<3, 1>() *= 1e-3;
        m.symmetries_discrete.push_back(T);
      }
    }
    if (e.contains("symmetries_continuous")) {
      ::c2f::detail::require(e["symmetries_continuous"].is_array() && e["symmetries_continuous"].size() <= 3, fn, where,
                             ": 'symmetries_continuous' must be an array of at most 3 entries");
      for (const auto& s : e["symmetries_continuous"]) {
        const std::vector<double> axis = detail::numbers(s, "axis", 3, where + " symmetries_continuous", fn);
        const std::vector<double> offset = detail::numbers(s, "offset", 3, where + " symmetries_continuous", fn);
        ContinuousSymmetry c;
        c.axis = Eigen::Vector3d(axis[0], axis[1], axis[2]);
        ::c2f::detail::require(c.axis.norm() > 1e-9, fn, where, ": a continuous symmetry's axis is zero");
        c.axis.normalize();
        c.offset = Eigen::Vector3d(offset[0], offset[1], offset[2]) * 1e-3;
        m.symmetries_continuous.push_back(c);
      }
    }
    out[m.id] = std::move(m);
  }
  ::c2f::detail::require(!out.empty(), fn, "'", file, "' lists no object");
  return out;
}

/// The camera of one image (scene_camera.json).
struct ImageCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;  ///< [pixels]
  double depth_scale = 1.0;               ///< depth [mm] = PNG value x depth_scale
  /// T_camera_world where the entry has cam_R_w2c / cam_t_w2c (else identity), [m]
  Eigen::Isometry3d T_camera_world = Eigen::Isometry3d::Identity();
};

/// Reads scene_camera.json. @throws c2f::invalid_argument on a missing file, bad JSON or a malformed entry
inline std::map<int, ImageCamera> read_scene_camera(const std::string& file) {
  const char* fn = "bop::read_scene_camera: ";
  const nlohmann::json j = detail::read_json(file, fn);
  ::c2f::detail::require(j.is_object(), fn, "'", file, "' must hold an object keyed by image id");
  std::map<int, ImageCamera> out;
  for (const auto& [key, e] : j.items()) {
    const std::string where = "'" + file + "' image " + key;
    const std::vector<double> K = detail::numbers(e, "cam_K", 9, where, fn);
    ImageCamera c;
    c.fx = K[0], c.fy = K[4], c.cx = K[2], c.cy = K[5];
    ::c2f::detail::require(c.fx > 0 && c.fy > 0, fn, where, ": cam_K's focal lengths must be > 0");
    if (e.contains("depth_scale")) {
      ::c2f::detail::require(e["depth_scale"].is_number() && e["depth_scale"].get<double>() > 0 &&
                                 std::isfinite(e["depth_scale"].get<double>()),
                             fn, where, ": depth_scale must be a positive number");
      c.depth_scale = e["depth_scale"].get<double>();
    }
    if (e.contains("cam_R_w2c") && e.contains("cam_t_w2c")) {
      c.T_camera_world.linear() = detail::rotation(detail::numbers(e, "cam_R_w2c", 9, where, fn), where, fn);
      const std::vector<double> t = detail::numbers(e, "cam_t_w2c", 3, where, fn);
      c.T_camera_world.translation() = Eigen::Vector3d(t[0], t[1], t[2]) * 1e-3;
    }
    out[detail::image_id(key, file, fn)] = c;
  }
  return out;
}

/// One annotated object instance of an image (scene_gt.json).
struct GtInstance {
  int obj_id = 0;
  Eigen::Matrix4d T_scene_model = Eigen::Matrix4d::Identity();  ///< model -> camera, [m]
};

/// Reads scene_gt.json. @throws c2f::invalid_argument on a missing file, bad JSON or a malformed entry
inline std::map<int, std::vector<GtInstance>> read_scene_gt(const std::string& file) {
  const char* fn = "bop::read_scene_gt: ";
  const nlohmann::json j = detail::read_json(file, fn);
  ::c2f::detail::require(j.is_object(), fn, "'", file, "' must hold an object keyed by image id");
  std::map<int, std::vector<GtInstance>> out;
  for (const auto& [key, list] : j.items()) {
    const std::string where = "'" + file + "' image " + key;
    ::c2f::detail::require(list.is_array(), fn, where, ": must be an array of instances");
    auto& v = out[detail::image_id(key, file, fn)];
    for (const auto& e : list) {
      ::c2f::detail::require(e.is_object() && e.contains("obj_id") && e["obj_id"].is_number_integer() &&
                                 e["obj_id"].get<long long>() >= 0 && e["obj_id"].get<long long>() <= 2147483647,
                             fn, where, ": an instance has no obj_id from 0 to 2^31 - 1");
      GtInstance g;
      g.obj_id = e["obj_id"].get<int>();
      g.T_scene_model.topLeftCorner<3, 3>() =
          detail::rotation(detail::numbers(e, "cam_R_m2c", 9, where, fn), where, fn);
      const std::vector<double> t = detail::numbers(e, "cam_t_m2c", 3, where, fn);
      g.T_scene_model.topRightCorner<3, 1>() = Eigen::Vector3d(t[0], t[1], t[2]) * 1e-3;
      v.push_back(g);
    }
  }
  return out;
}

/// True when `dir` is one BOP scene (it has scene_camera.json and a depth/ folder).
inline bool is_scene_dir(const std::string& dir) {
  namespace fs = std::filesystem;
  return fs::is_regular_file(fs::path(dir) / "scene_camera.json") && fs::is_directory(fs::path(dir) / "depth");
}

/// True when `dir` is a BOP models folder (it has models_info.json).
inline bool is_models_dir(const std::string& dir) {
  return std::filesystem::is_regular_file(std::filesystem::path(dir) / "models_info.json");
}

/// The scenes of `dir`: `dir` itself when it is one scene, else its sub-folders that are scenes, sorted.
/// @throws c2f::invalid_argument when there is none
inline std::vector<std::string> scene_dirs(const std::string& dir) {
  namespace fs = std::filesystem;
  ::c2f::detail::require(fs::is_directory(dir), "bop::scene_dirs: '", dir, "' is not a folder");
  if (is_scene_dir(dir)) return {dir};
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory() && is_scene_dir(e.path().string())) out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  ::c2f::detail::require(!out.empty(), "bop::scene_dirs: '", dir,
                         "' is no BOP scene (scene_camera.json + depth/) and holds none");
  return out;
}

/// The scene id of a scene folder (its name, "000048" -> 48). @throws c2f::invalid_argument otherwise
inline int scene_id(const std::string& scene_dir) {
  const std::string name = std::filesystem::path(scene_dir).lexically_normal().filename().string().empty()
                               ? std::filesystem::path(scene_dir).lexically_normal().parent_path().filename().string()
                               : std::filesystem::path(scene_dir).lexically_normal().filename().string();
  const auto id = object_id(name);
  ::c2f::detail::require(id.has_value(), "bop::scene_id: the scene folder '", scene_dir,
                         "' is not named by its id (e.g. 000048)");
  return *id;
}

/// The image file of image `im_id` in `scene_dir/sub` (IMAGE.png, .jpg or .tif), or "" when there is none.
inline std::string image_file(const std::string& scene_dir, const char* sub, int im_id) {
  namespace fs = std::filesystem;
  std::ostringstream os;
  os << std::string(6 - std::min<std::size_t>(6, std::to_string(im_id).size()), '0') << im_id;
  for (const char* ext : {".png", ".jpg", ".tif", ".jpeg", ".tiff"}) {
    const fs::path p = fs::path(scene_dir) / sub / (os.str() + ext);
    if (fs::is_regular_file(p)) return p.string();
  }
  return {};
}

/// One row of a BOP results CSV, in metres.
struct Result {
  int scene_id = 0, im_id = 0, obj_id = 0;
  double score = 0.0;
  Eigen::Matrix4d T_scene_model = Eigen::Matrix4d::Identity();  ///< model -> camera, [m]
  double time = -1.0;                                           ///< [s] per image; -1 when unknown
};

/// Writes results in the BOP format (R row-major, t in mm). The file is written to NAME.tmp and renamed.
/// @throws c2f::invalid_argument when the file cannot be written
inline void write_results_csv(const std::string& file, const std::vector<Result>& results) {
  std::ostringstream os;
  os.precision(9);
  os << "scene_id,im_id,obj_id,score,R,t,time\n";
  for (const Result& r : results) {
    os << r.scene_id << ',' << r.im_id << ',' << r.obj_id << ',' << r.score << ',';
    for (int i = 0; i < 9; ++i) os << (i ? " " : "") << r.T_scene_model(i / 3, i % 3);
    os << ',';
    for (int i = 0; i < 3; ++i) os << (i ? " " : "") << 1e3 * r.T_scene_model(i, 3);
    os << ',' << r.time << '\n';
  }
  const std::string tmp = file + ".tmp";
  {
    std::ofstream f(tmp, std::ios::trunc);
    f << os.str();
    f.flush();
    if (!f) {
      std::error_code ec;
      std::filesystem::remove(tmp, ec);
      ::c2f::detail::throw_invalid("bop::write_results_csv: cannot write '", file, "'");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, file, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    ::c2f::detail::throw_invalid("bop::write_results_csv: cannot write '", file, "'");
  }
}

/// Reads a BOP results CSV. @throws c2f::invalid_argument naming the line on anything malformed
inline std::vector<Result> read_results_csv(const std::string& file) {
  const char* fn = "bop::read_results_csv: ";
  std::ifstream in(file);
  ::c2f::detail::require(bool(in), fn, "cannot read '", file, "': no such file or unreadable");
  std::string line;
  std::vector<Result> out;
  std::size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    if (number == 1 && line.rfind("scene_id", 0) == 0) continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    const std::string where = "'" + file + "' line " + std::to_string(number);
    ::c2f::detail::require(cells.size() == 7, fn, where, ": expected 7 comma-separated fields, found ", cells.size());
    Result r;
    auto numbers = [&](const std::string& s, std::size_t n, const char* what) {
      std::istringstream is(s);
      std::vector<double> v;
      for (double x; is >> x;) v.push_back(x);
      ::c2f::detail::require(
          v.size() == n && is.eof() && std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); }), fn,
          where, ": '", what, "' must hold ", n, " finite numbers");
      return v;
    };
    auto id = [&](const std::string& s, const char* what) {  // a whole number an int holds (a fuzzer's find:
      const double x = numbers(s, 1, what)[0];               // 2e58 converted to int is undefined behaviour)
      ::c2f::detail::require(x >= 0 && x <= 2147483647.0 && x == std::floor(x), fn, where, ": '", what,
                             "' must be a whole number from 0 to 2^31 - 1");
      return int(x);
    };
    r.scene_id = id(cells[0], "scene_id");
    r.im_id = id(cells[1], "im_id");
    r.obj_id = id(cells[2], "obj_id");
    r.score = numbers(cells[3], 1, "score")[0];
    r.T_scene_model.topLeftCorner<3, 3>() = detail::rotation(numbers(cells[4], 9, "R"), where, fn);
    const std::vector<double> t = numbers(cells[5], 3, "t");
    r.T_scene_model.topRightCorner<3, 1>() = Eigen::Vector3d(t[0], t[1], t[2]) * 1e-3;
    r.time = numbers(cells[6], 1, "time")[0];
    out.push_back(r);
  }
  return out;
}

}  // namespace c2f::bop
