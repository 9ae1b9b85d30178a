// `c2f synth` (see synth.hpp): rendering a Willow-like data set with exact ground truth.
#include "synth.hpp"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "c2f/core/detail/random.hpp"
#include "c2f/core/error.hpp"
#include "c2f/search/indexed_cloud.hpp"

namespace c2f::synth {
namespace fs = std::filesystem;

std::vector<Mesh> load_mesh_folder(const std::string& dir) {
  detail::require(fs::is_directory(dir), "--meshes '", dir, "': no such folder");
  std::vector<std::pair<std::string, fs::path>> found;
  auto is_mesh = [](const fs::path& p) { return p.extension() == ".obj" || p.extension() == ".ply"; };
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && is_mesh(e.path())) found.emplace_back(e.path().stem().string(), e.path());
    if (e.is_directory()) {
      std::vector<fs::path> inside;
      for (const auto& f : fs::directory_iterator(e.path()))
        if (f.is_regular_file() && is_mesh(f.path())) inside.push_back(f.path());
      std::sort(inside.begin(), inside.end());
      if (!inside.empty()) found.emplace_back(e.path().filename().string(), inside.front());
    }
  }
  std::sort(found.begin(), found.end());
  detail::require(!found.empty(), "--meshes '", dir, "' holds no NAME.obj / NAME.ply or NAME/ folder with one");
  std::vector<Mesh> meshes;
  for (const auto& [name, path] : found)
    meshes.push_back(path.extension() == ".obj" ? load_obj(path.string(), name) : load_ply(path.string(), name));
  return meshes;
}

Symmetry detect_symmetry(const Mesh& mesh, float tolerance) {
  // a dense reference sampling (its own spacing must be well below the tolerance) and sparse queries
  const double spacing = std::sqrt(mesh.area() / 200000.0);
  const std::size_t n_ref =
      spacing < tolerance / 4 ? 200000 : std::size_t(16.0 * mesh.area() / double(tolerance * tolerance)) + 1;
  const std::vector<Eigen::Vector3f> ref = sample_surface(mesh, std::min<std::size_t>(n_ref, 2000000), 17);
  const std::vector<Eigen::Vector3f> s = sample_surface(mesh, 2000, 18);
  Eigen::Matrix3Xf pts(3, Eigen::Index(s.size())), rpts(3, Eigen::Index(ref.size()));
  for (std::size_t i = 0; i < s.size(); ++i) pts.col(Eigen::Index(i)) = s[i];
  for (std::size_t i = 0; i < ref.size(); ++i) rpts.col(Eigen::Index(i)) = ref[i];
  const IndexedCloud<> cloud(rpts);
  Symmetry sym;
  // the axis: vertical, through the middle of the bounds (the centroid is biased by uneven caps)
  sym.centre = mesh.bounds().center();
  sym.centre.z() = 0;
  auto residual = [&](float angle) {
    const Eigen::Matrix3f R = Eigen::AngleAxisf(angle, Eigen::Vector3f::UnitZ()).toRotationMatrix();
    return mean_nearest_distance(cloud, (R * (pts.colwise() - sym.centre)).colwise() + sym.centre);
  };
  const float pi = float(M_PI);
  if (residual(pi) > tolerance) return sym;  // order 0
  sym.order = 2;
  if (residual(pi / 2) > tolerance) return sym;
  sym.order = 4;
  for (float a : {0.37f, 0.91f, 1.3f, 2.2f})
    if (residual(a) > tolerance) return sym;
  sym.order = -1;
  return sym;
}

std::vector<Mesh> dataset_objects(const SynthParams& p) {
  std::vector<Mesh> objects;
  if (p.meshes_dir.empty()) {
    objects = generated_objects(p.objects == 0 ? 12 : p.objects, p.seed);
  } else {
    objects = load_mesh_folder(p.meshes_dir);
    detail::require(p.objects <= objects.size(), "--objects ", p.objects, ": '", p.meshes_dir, "' holds only ",
                    objects.size(), " meshes");
    if (p.objects > 0) objects.resize(p.objects);
  }
  return objects;
}

void write_pose(const std::string& file, const Eigen::Matrix4f& T) {
  std::ofstream out(file);
  detail::require(bool(out), "cannot write '", file, "'");
  out << std::setprecision(9);
  for (int r = 0; r < 4; ++r) out << T(r, 0) << ' ' << T(r, 1) << ' ' << T(r, 2) << ' ' << T(r, 3) << '\n';
  detail::require(bool(out), "writing '", file, "' failed");
}

std::string lzf_compress(const std::string& in) {
  // liblzf's format, as PCL's lzfDecompress reads it: a control byte c < 32 starts c + 1 literal
  // bytes; otherwise a back reference of length (c >> 5) + 2 (7: plus the next byte) at distance
  // ((c & 31) << 8 | next byte) + 1. Greedy matching through a hash of 3-byte sequences.
  const std::size_t n = in.size();
  const auto* b = reinterpret_cast<const unsigned char*>(in.data());
  std::string out;
  out.reserve(n / 2 + 64);
  constexpr std::size_t hash_bits = 16, max_off = 1u << 13, max_len = 2 + 7 + 255;
  std::vector<std::int64_t> table(std::size_t(1) << hash_bits, -1);
  auto hash = [&](std::size_t i) {
    const std::uint32_t v = std::uint32_t(b[i]) << 16 | std::uint32_t(b[i + 1]) << 8 | b[i + 2];
    return std::size_t((v * 2654435761u) >> (32 - hash_bits));
  };
  std::size_t lit_start = 0, i = 0;
  auto flush_literals = [&](std::size_t end) {
    while (lit_start < end) {
      const std::size_t run = std::min<std::size_t>(32, end - lit_start);
      out.push_back(char(run - 1));
      out.append(in, lit_start, run);
      lit_start += run;
    }
  };
  while (i + 2 < n) {
    const std::size_t h = hash(i);
    const std::int64_t ref = table[h];
    table[h] = std::int64_t(i);
    if (ref >= 0 && i - std::size_t(ref) <= max_off && b[ref] == b[i] && b[ref + 1] == b[i + 1] &&
        b[ref + 2] == b[i + 2]) {
      std::size_t len = 3;
      const std::size_t limit = std::min(max_len, n - i);
      while (len < limit && b[std::size_t(ref) + len] == b[i + len]) ++len;
      flush_literals(i);
      const std::size_t off = i - std::size_t(ref) - 1, l = len - 2;
      if (l < 7) {
        out.push_back(char((l << 5) | (off >> 8)));
      } else {
        out.push_back(char((7 << 5) | (off >> 8)));
        out.push_back(char(l - 7));
      }
      out.push_back(char(off & 0xff));
      for (std::size_t k = i + 1; k < i + len && k + 2 < n; ++k) table[hash(k)] = std::int64_t(k);
      i += len;
      lit_start = i;
    } else {
      ++i;
    }
  }
  flush_literals(n);
  return out;
}

void write_pcd(const std::string& file, const RenderBuffers& b, const Camera& cam,
               const std::vector<std::uint32_t>& labels, const std::vector<int>& crop, bool scan) {
  const int u0 = crop.empty() ? 0 : crop[0], v0 = crop.empty() ? 0 : crop[1];
  const int u1 = crop.empty() ? b.width - 1 : crop[2], v1 = crop.empty() ? b.height - 1 : crop[3];
  const bool with_label = !labels.empty();
  std::vector<std::size_t> pixels;  // the pixels written, row by row
  for (int v = v0; v <= v1; ++v)
    for (int u = u0; u <= u1; ++u) {
      const std::size_t k = std::size_t(v) * std::size_t(b.width) + std::size_t(u);
      if (!scan || std::isfinite(b.depth[k])) pixels.push_back(k);
    }
  const std::size_t n = pixels.size();
  const std::size_t w = scan ? n : std::size_t(u1 - u0 + 1), h = scan ? 1 : std::size_t(v1 - v0 + 1);
  std::ostringstream head;
  head << "# .PCD v0.7 - Point Cloud Data file format (c2f synth)\nVERSION 0.7\n"
       << "FIELDS x y z" << (scan ? "" : " rgba") << (with_label ? " label" : "") << "\nSIZE 4 4 4"
       << (scan ? "" : " 4") << (with_label ? " 4" : "") << "\nTYPE F F F" << (scan ? "" : " U")
       << (with_label ? " U" : "") << "\nCOUNT 1 1 1" << (scan ? "" : " 1") << (with_label ? " 1" : "") << "\nWIDTH "
       << w << "\nHEIGHT " << h << "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << n << "\nDATA binary_compressed\n";
  // binary_compressed holds the fields one after the other (all x, then all y, ...), LZF-compressed
  const std::size_t colour_field = scan ? 0 : 1, fields = 3 + colour_field + (with_label ? 1 : 0);
  std::string data(n * fields * 4, '\0');
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t k = pixels[i];
    const int u = int(k % std::size_t(b.width)), v = int(k / std::size_t(b.width));
    const bool valid = std::isfinite(b.depth[k]);
    const Eigen::Vector3f p = valid ? b.point(cam, u, v) : Eigen::Vector3f(nan, nan, nan);
    for (int f = 0; f < 3; ++f) std::memcpy(&data[(std::size_t(f) * n + i) * 4], &p[f], 4);
    if (!scan) {
      const Eigen::Vector3f c = b.colour[k];
      const std::uint32_t rgba = 0xFF000000u | (std::uint32_t(std::lround(c.x() * 255)) << 16) |
                                 (std::uint32_t(std::lround(c.y() * 255)) << 8) |
                                 std::uint32_t(std::lround(c.z() * 255));
      std::memcpy(&data[(3 * n + i) * 4], &rgba, 4);
    }
    if (with_label) std::memcpy(&data[((3 + colour_field) * n + i) * 4], &labels[k], 4);
  }
  const std::string packed = lzf_compress(data);
  const auto sizes = std::array<std::uint32_t, 2>{std::uint32_t(packed.size()), std::uint32_t(data.size())};
  const std::string tmp = file + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    detail::require(bool(out), "cannot write '", tmp, "'");
    const std::string hs = head.str();
    out.write(hs.data(), std::streamsize(hs.size()));
    out.write(reinterpret_cast<const char*>(sizes.data()), 8);
    out.write(packed.data(), std::streamsize(packed.size()));
    detail::require(bool(out), "writing '", tmp, "' failed");
  }
  fs::rename(tmp, file);
}

namespace {

/// T_camera_world of a camera at `eye` looking at `target`, world z up (camera x right, y down).
Eigen::Isometry3f look_at(const Eigen::Vector3f& eye, const Eigen::Vector3f& target) {
  const Eigen::Vector3f z = (target - eye).normalized();
  Eigen::Vector3f x = z.cross(Eigen::Vector3f::UnitZ());
  if (x.norm() < 1e-6f) x = Eigen::Vector3f::UnitX();
  x.normalize();
  const Eigen::Vector3f y = z.cross(x);
  Eigen::Matrix3f R_world_cam;
  R_world_cam << x, y, z;
  Eigen::Isometry3f T_world_cam = Eigen::Isometry3f::Identity();
  T_world_cam.linear() = R_world_cam;
  T_world_cam.translation() = eye;
  return T_world_cam.inverse();
}

Eigen::Vector3f spherical(float distance, float azimuth, float elevation) {
  return distance * Eigen::Vector3f(std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
                                    std::sin(elevation));
}

std::vector<double> row_major(const Eigen::Matrix4f& T) {
  std::vector<double> v;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) v.push_back(double(T(r, c)));
  return v;
}

std::size_t count_id(const RenderBuffers& b, std::int32_t id) {
  return std::size_t(std::count(b.id.begin(), b.id.end(), id));
}

std::string two(std::size_t i) {
  const std::string s = std::to_string(i);
  return s.size() < 2 ? "0" + s : s;
}

Mesh make_table(std::uint64_t seed) {
  Mesh t = make_box("table", 1.4f, 1.0f, 0.03f, seed);
  for (auto& v : t.vertices) v.z() -= 0.03f;                                             // top at z = 0
  for (auto& c : t.texture.texels) c = 0.45f * c + Eigen::Vector3f(0.35f, 0.28f, 0.2f);  // a muted, wood-like print
  return t;
}

}  // namespace

void write_dataset(const std::string& out_dir, const SynthParams& p, const Log& log) {
  detail::require(p.views_per_scene >= 1, "synth: views per scene must be >= 1");
  detail::require(p.min_per_scene >= 1 && p.min_per_scene <= p.max_per_scene, "synth: objects per scene: min ",
                  p.min_per_scene, " > max ", p.max_per_scene);
  detail::require(p.training_views >= 1, "synth: training views must be >= 1");
  detail::require(p.gap >= 0.0f && p.gap <= 1.0f, "synth: the gap between objects must be in [0, 1] m");
  detail::require(!p.point_models || (p.point_model_points >= 100 && p.point_model_points <= 10000000),
                  "synth: a point model needs 100 to 10^7 points");
  detail::require(!p.laser || (p.laser_factor >= 1 && p.laser_factor <= 8), "synth: the laser factor must be 1-8");
  std::vector<Mesh> objects = dataset_objects(p);
  if (p.point_models) {  // each model's frame moved so that its origin lies 0.3-0.6 m from its points
    detail::SplitMix64 rng(p.seed, 0x0ff5e7);
    for (Mesh& m : objects) {
      Eigen::Vector3f dir(float(rng.uniform() - 0.5), float(rng.uniform() - 0.5), float(rng.uniform() - 0.5));
      if (dir.norm() < 1e-3f) dir = Eigen::Vector3f::UnitX();
      const Eigen::Vector3f offset = float(0.3 + 0.3 * rng.uniform()) * dir.normalized();
      for (auto& v : m.vertices) v += offset;
    }
  }
  const fs::path out(out_dir);
  if (fs::exists(out) && !fs::is_empty(out)) {
    // a previous data set is replaced (stale scenes would be evaluated); anything else is left alone
    detail::require(fs::exists(out / "dataset.json"), "synth: '", out_dir,
                    "' exists and is not a c2f synth folder (no dataset.json): refusing to write into it");
    for (const char* sub : {"models", "meshes", "scenes"}) fs::remove_all(out / sub);
    fs::remove(out / "dataset.json");
  }
  fs::create_directories(out / "models");
  fs::create_directories(out / "meshes");
  fs::create_directories(out / "scenes");
  const Camera& cam = p.camera;
  std::vector<Symmetry> symmetry;
  for (const Mesh& m : objects) {
    symmetry.push_back(detect_symmetry(m));
    save_ply(m, (out / "meshes" / (m.name + ".ply")).string());
  }
  // training: the object alone on a turntable, the camera at three elevations in turn; or its bare points
  for (std::size_t o = 0; o < objects.size() && p.point_models; ++o) {
    const std::vector<Eigen::Vector3f> pts =
        sample_surface(objects[o], p.point_model_points, detail::SplitMix64(p.seed, 0x9017 + o).next());
    std::ostringstream ply;
    ply << "ply\nformat ascii 1.0\ncomment c2f synth: " << objects[o].name << ", points only, mm\nelement vertex "
        << pts.size() << "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    ply.setf(std::ios::fixed);
    ply.precision(4);
    for (const auto& q : pts) ply << 1000.0f * q.x() << ' ' << 1000.0f * q.y() << ' ' << 1000.0f * q.z() << '\n';
    std::ofstream f(out / "models" / (objects[o].name + ".ply"));
    f << ply.str();
    detail::require(bool(f), "synth: cannot write the point model of '", objects[o].name, "'");
  }
  for (std::size_t o = 0; o < objects.size() && !p.point_models; ++o) {
    const Mesh& m = objects[o];
    const fs::path dir = out / "models" / m.name;
    fs::create_directories(dir);
    const Eigen::Vector3f target = m.bounds().center();
    for (std::size_t v = 0; v < p.training_views; ++v) {
      const float azimuth = 2.0f * float(M_PI) * float(v) / float(p.training_views);
      const float elevation = float(M_PI) / 180.0f * (25.0f + 20.0f * float(v % 3));
      const Eigen::Isometry3f T_cam_model =
          look_at(target + spherical(p.training_distance, azimuth, elevation), target);
      RenderBuffers b(cam.width, cam.height);
      render({{&m, T_cam_model, 0}}, cam, b);
      apply_sensor(b, cam, p.sensor,
                   detail::SplitMix64(p.seed, (std::uint64_t(o) << 20) | v).next());  // (object, view)
      int u0 = cam.width, v0 = cam.height, u1 = -1, v1 = -1;
      for (int y = 0; y < cam.height; ++y)
        for (int x = 0; x < cam.width; ++x)
          if (std::isfinite(b.depth[std::size_t(y) * std::size_t(cam.width) + std::size_t(x)])) {
            u0 = std::min(u0, x), v0 = std::min(v0, y), u1 = std::max(u1, x), v1 = std::max(v1, y);
          }
      detail::require(u1 >= 0, "synth: object '", m.name, "' is not visible in training view ", v);
      const int margin = 4;
      const std::vector<int> crop{std::max(0, u0 - margin), std::max(0, v0 - margin),
                                  std::min(cam.width - 1, u1 + margin), std::min(cam.height - 1, v1 + margin)};
      write_pcd((dir / ("view_" + two(v) + ".pcd")).string(), b, cam, {}, crop);
      write_pose((dir / ("view_" + two(v) + ".txt")).string(), T_cam_model.matrix());
    }
    if (log)
      log("synth: training views of '" + m.name + "' (" + std::to_string(o + 1) + "/" + std::to_string(objects.size()) +
          ")");
  }
  // scenes
  const Mesh table = make_table(p.seed ^ 0x7ab1e);
  std::vector<Mesh> blobs;
  for (std::size_t j = 0; j < 6; ++j)
    blobs.push_back(make_blob("distractor_" + std::to_string(j), 0.03f + 0.008f * float(j), p.seed * 31 + j));
  std::vector<Mesh> pebbles;  // clutter: smaller shapes, radius 1.2-2.5 cm
  for (std::size_t j = 0; j < 8 && p.clutter > 0; ++j)
    pebbles.push_back(make_blob("clutter_" + std::to_string(j), 0.012f + 0.0018f * float(j), p.seed * 37 + j));
  for (std::size_t s = 0; s < p.scenes; ++s) {
    detail::SplitMix64 rng(p.seed, 1000 + s);
    struct Placed {
      const Mesh* mesh;
      Eigen::Isometry3f T_world_model;
      std::int32_t id;
      float radius;
    };
    std::vector<Placed> best;
    std::vector<Eigen::Isometry3f> best_cams;
    std::vector<std::vector<double>> best_visible;
    double best_min = -1;
    for (int attempt = 0; attempt < 60 && best_min < p.min_visible; ++attempt) {
      std::vector<Placed> placed;
      const std::size_t n_obj =
          std::min(objects.size(), p.min_per_scene + rng.below(p.max_per_scene - p.min_per_scene + 1));
      std::vector<std::size_t> order(objects.size());
      for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
      for (std::size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[rng.below(i)]);
      const std::size_t n_dis = p.max_distractors == 0 ? 0 : 1 + rng.below(p.max_distractors);
      std::vector<const Mesh*> todo;
      for (std::size_t i = 0; i < n_obj; ++i) todo.push_back(&objects[order[i]]);
      for (std::size_t j = 0; j < n_dis; ++j) todo.push_back(&blobs[rng.below(blobs.size())]);
      for (std::size_t j = 0; j < p.clutter; ++j) todo.push_back(&pebbles[rng.below(pebbles.size())]);
      bool ok = true;
      for (std::size_t i = 0; i < todo.size() && ok; ++i) {
        const Mesh& m = *todo[i];
        const Eigen::AlignedBox3f b = m.bounds();
        float radius = 0;
        const Eigen::Vector3f c = b.center();
        for (const auto& v : m.vertices)
          radius = std::max(radius, Eigen::Vector2f(v.x() - c.x(), v.y() - c.y()).norm());
        ok = false;
        for (int t = 0; t < 200 && !ok; ++t) {
          const Eigen::Vector2f xy(float(rng.uniform() * 0.56 - 0.28), float(rng.uniform() * 0.40 - 0.20));
          bool free = true;
          for (const Placed& q : placed)
            if ((q.T_world_model * q.mesh->bounds().center()).head<2>().operator-(xy).norm() <
                q.radius + radius + (i < n_obj + n_dis ? p.gap : 0.015f))
              free = false;
          if (!free) continue;
          const float yaw = float(rng.uniform() * 2 * M_PI);
          Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
          T.linear() = Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
          // the bounds' centre goes to xy, the lowest point onto the table
          T.translation() =
              Eigen::Vector3f(xy.x(), xy.y(), 0) - T.linear() * Eigen::Vector3f(c.x(), c.y(), b.min().z());
          const auto id = std::int32_t(i < n_obj ? 10 + i : 100 + (i - n_obj));
          placed.push_back({&m, T, id, radius});
          ok = true;
        }
        if (!ok && i >= n_obj + n_dis) ok = true;  // no room left for this piece of clutter: without it
      }
      if (!ok) continue;
      // viewpoints around the table
      const float az0 = float(rng.uniform() * 2 * M_PI);
      std::vector<Eigen::Isometry3f> cams;
      for (std::size_t v = 0; v < p.views_per_scene; ++v) {
        const float az =
            az0 + 2.0f * float(M_PI) * float(v) / float(p.views_per_scene) + float((rng.uniform() - 0.5) * 0.5);
        const float el = float(M_PI) / 180.0f * float(35 + 20 * rng.uniform());
        const float dist = float(0.85 + 0.25 * rng.uniform());
        const Eigen::Vector3f target(float((rng.uniform() - 0.5) * 0.1), float((rng.uniform() - 0.5) * 0.1), 0.05f);
        cams.push_back(look_at(target + spherical(dist, az, el), target));
      }
      // visible fraction of each database object in each view
      std::vector<std::vector<double>> visible(p.views_per_scene);
      double min_vis = 1;
      for (std::size_t v = 0; v < cams.size(); ++v) {
        std::vector<Instance> inst{{&table, cams[v], 0}};
        for (const Placed& q : placed) inst.push_back({q.mesh, cams[v] * q.T_world_model, q.id});
        RenderBuffers all(cam.width, cam.height);
        render(inst, cam, all);
        for (std::size_t i = 0; i < n_obj; ++i) {
          RenderBuffers alone(cam.width, cam.height);
          render({{placed[i].mesh, cams[v] * placed[i].T_world_model, placed[i].id}}, cam, alone);
          const std::size_t n_alone = count_id(alone, placed[i].id);
          const double f = n_alone == 0 ? 0.0 : double(count_id(all, placed[i].id)) / double(n_alone);
          visible[v].push_back(f);
          min_vis = std::min(min_vis, f);
        }
      }
      if (min_vis > best_min) {
        best_min = min_vis;
        best = placed;
        best_cams = cams;
        best_visible = visible;
      }
    }
    detail::require(!best.empty(), "synth: could not place the objects of scene ", s, " on the table");
    std::size_t n_obj = 0;
    for (const Placed& q : best) n_obj += q.id < 100 ? 1 : 0;
    Camera scam = cam;  // the scenes' camera: the laser's resolution is laser_factor times as fine
    SensorModel sensor = p.sensor;
    if (p.laser) {
      const float f = float(p.laser_factor);
      scam.width *= p.laser_factor, scam.height *= p.laser_factor;
      scam.fx *= f, scam.fy *= f, scam.cx = (cam.cx + 0.5f) * f - 0.5f, scam.cy = (cam.cy + 0.5f) * f - 0.5f;
      sensor = laser_sensor();
      sensor.noise = p.sensor.noise;
    }
    for (std::size_t v = 0; v < best_cams.size(); ++v) {
      std::vector<Instance> inst{{&table, best_cams[v], 0}};
      for (const Placed& q : best) inst.push_back({q.mesh, best_cams[v] * q.T_world_model, q.id});
      RenderBuffers b(scam.width, scam.height);
      render(inst, scam, b);
      std::vector<std::uint32_t> labels(b.id.size());
      for (std::size_t k = 0; k < labels.size(); ++k) labels[k] = b.id[k] < 0 ? 0u : std::uint32_t(b.id[k]);
      apply_sensor(b, scam, sensor,
                   detail::SplitMix64(p.seed, (std::uint64_t(1) << 62) | (std::uint64_t(s) << 20) | v).next());
      for (std::size_t k = 0; k < labels.size(); ++k)
        if (!std::isfinite(b.depth[k])) labels[k] = 0;
      std::vector<int> crop;  // a scan: the objects' pixels and a margin of a fortieth of the image around them
      if (p.laser) {
        int u0 = scam.width, v0 = scam.height, u1 = -1, v1 = -1;
        for (std::size_t k = 0; k < labels.size(); ++k)
          if (labels[k] >= 10) {
            const int u = int(k % std::size_t(scam.width)), vv = int(k / std::size_t(scam.width));
            u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, vv), v1 = std::max(v1, vv);
          }
        const int m = scam.width / 40;
        if (u1 >= 0)
          crop = {std::max(0, u0 - m), std::max(0, v0 - m), std::min(scam.width - 1, u1 + m),
                  std::min(scam.height - 1, v1 + m)};
      }
      char stem[64];
      std::snprintf(stem, sizeof stem, "scene_%03zu_%zu", s, v);
      write_pcd((out / "scenes" / (std::string(stem) + ".pcd")).string(), b, scam, labels, crop, p.laser);
      nlohmann::ordered_json gt;
      gt["scene"] = std::string(stem) + ".pcd";
      gt["units"] = "m";
      gt["objects"] = nlohmann::ordered_json::array();
      gt["distractors"] = nlohmann::ordered_json::array();
      for (std::size_t i = 0; i < best.size(); ++i) {
        const Placed& q = best[i];
        const Eigen::Matrix4f T = (best_cams[v] * q.T_world_model).matrix();
        if (i < n_obj) {
          const std::size_t o =
              std::size_t(std::find_if(objects.begin(), objects.end(), [&](const Mesh& m) { return &m == q.mesh; }) -
                          objects.begin());
          nlohmann::ordered_json e;
          e["object"] = q.mesh->name;
          e["T_scene_model"] = row_major(T);
          e["label"] = q.id;
          e["visible_fraction"] = best_visible[v][i];
          e["symmetry"] = {{"order", symmetry[o].order},
                           {"axis", {0, 0, 1}},
                           {"centre", {symmetry[o].centre.x(), symmetry[o].centre.y(), symmetry[o].centre.z()}}};
          e["mesh"] = "../meshes/" + q.mesh->name + ".ply";
          gt["objects"].push_back(e);
        } else {
          gt["distractors"].push_back({{"shape", q.mesh->name}, {"label", q.id}, {"T_scene_model", row_major(T)}});
        }
      }
      gt["camera"] = {{"width", scam.width}, {"height", scam.height}, {"fx", scam.fx},
                      {"fy", scam.fy},       {"cx", scam.cx},         {"cy", scam.cy}};
      std::ofstream js(out / "scenes" / (std::string(stem) + ".json"));
      js << gt.dump(2) << '\n';
      detail::require(bool(js), "writing the ground truth of '", stem, "' failed");
    }
    if (log && best_min < p.min_visible) {
      char line[160];
      std::snprintf(line, sizeof line,
                    "synth: warning: scene %zu: after 60 layouts an object still shows only %.2f (< %.2f)", s + 1,
                    best_min, p.min_visible);
      log(line);
    }
    if (log) {
      char line[160];
      std::snprintf(line, sizeof line, "synth: scene %zu/%zu: %zu objects, %zu distractors, least visible %.2f", s + 1,
                    p.scenes, n_obj, best.size() - n_obj, best_min);
      log(line);
    }
  }
  nlohmann::ordered_json d;
  d["generator"] = "c2f synth";
  d["seed"] = p.seed;
  d["meshes"] = p.meshes_dir.empty() ? "generated" : p.meshes_dir;
  d["objects"] = nlohmann::ordered_json::array();
  for (std::size_t o = 0; o < objects.size(); ++o)
    d["objects"].push_back({{"name", objects[o].name}, {"symmetry_order", symmetry[o].order}});
  d["scenes"] = p.scenes;
  d["views_per_scene"] = p.views_per_scene;
  d["training_views"] = p.training_views;
  d["min_visible"] = p.min_visible;
  d["sensor_noise"] = p.sensor.noise;
  d["gap"] = p.gap;
  d["point_models"] = p.point_models;
  if (p.clutter) d["clutter"] = p.clutter;
  if (p.laser) d["laser_factor"] = p.laser_factor;
  std::ofstream js(out / "dataset.json");
  js << d.dump(2) << '\n';
}

}  // namespace c2f::synth
