// Tests of `c2f synth` (examples/common/synth.hpp, render.hpp, mesh.hpp): same seed, same bytes; the
// ground truth puts the meshes onto the rendered depth; the sensor model's noise; mesh readers.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "c2f/search/indexed_cloud.hpp"
#include "examples/common/synth.hpp"
#include "mesh_distance.hpp"
#include "test_helpers.hpp"

namespace fs = std::filesystem;
using namespace c2f::synth;

using c2f::test::scratch;  // folders in the test process's own scratch folder, removed when it ends

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// LZF decompression, written from the format (liblzf: control byte < 32 = that many + 1 literals,
/// else a back reference); independent of the writer's code.
std::string lzf_decompress(const std::string& in, std::size_t out_size) {
  std::string out;
  std::size_t i = 0;
  while (i < in.size()) {
    const unsigned c = std::uint8_t(in[i++]);
    if (c < 32) {
      if (i + c + 1 > in.size()) throw std::runtime_error("LZF: a literal run past the end");
      out.append(in, i, c + 1);
      i += c + 1;
      continue;
    }
    std::size_t len = c >> 5;
    if (len == 7) len += std::uint8_t(in[i++]);
    const std::size_t off = ((c & 31u) << 8) + std::uint8_t(in[i++]) + 1;
    if (off > out.size()) throw std::runtime_error("LZF: a back reference before the start");
    for (std::size_t k = 0, from = out.size() - off; k < len + 2; ++k) out.push_back(out[from + k]);
  }
  REQUIRE(out.size() == out_size);
  return out;
}

/// Reads the binary_compressed PCDs that write_pcd writes: xyz and label (0 without a label field).
struct Pcd {
  int width = 0, height = 0;
  std::vector<Eigen::Vector3f> xyz;
  std::vector<std::uint32_t> label;
  bool colour = false;  ///< an rgba field
};
Pcd read_pcd(const fs::path& p) {
  const std::string s = slurp(p);
  const std::string tag = "DATA binary_compressed\n";
  const std::size_t data = s.find(tag);
  REQUIRE(data != std::string::npos);
  std::istringstream head(s.substr(0, data));
  std::string line;
  Pcd out;
  bool has_label = false;
  std::size_t fields = 0;
  while (std::getline(head, line)) {
    if (line.rfind("WIDTH", 0) == 0) out.width = std::stoi(line.substr(6));
    if (line.rfind("HEIGHT", 0) == 0) out.height = std::stoi(line.substr(7));
    if (line.rfind("FIELDS", 0) == 0) {
      has_label = line.find("label") != std::string::npos;
      out.colour = line.find("rgba") != std::string::npos;
      fields = std::size_t(std::count(line.begin(), line.end(), ' '));
    }
  }
  REQUIRE(fields == 3 + std::size_t(out.colour) + std::size_t(has_label));
  const std::size_t n = std::size_t(out.width) * std::size_t(out.height);
  std::uint32_t sizes[2];
  std::memcpy(sizes, s.data() + data + tag.size(), 8);
  REQUIRE(s.size() == data + tag.size() + 8 + sizes[0]);
  REQUIRE(sizes[1] == n * fields * 4);
  const std::string raw = lzf_decompress(s.substr(data + tag.size() + 8), sizes[1]);
  for (std::size_t i = 0; i < n; ++i) {  // one field after the other
    Eigen::Vector3f v;
    for (int f = 0; f < 3; ++f) std::memcpy(&v[f], raw.data() + (std::size_t(f) * n + i) * 4, 4);
    std::uint32_t l = 0;
    if (has_label) std::memcpy(&l, raw.data() + ((fields - 1) * n + i) * 4, 4);
    out.xyz.push_back(v);
    out.label.push_back(l);
  }
  return out;
}

Eigen::Matrix4f matrix(const nlohmann::json& a) {
  Eigen::Matrix4f T;
  for (int i = 0; i < 16; ++i) T(i / 4, i % 4) = a[std::size_t(i)].get<float>();
  return T;
}

SynthParams small_params() {
  SynthParams p;
  p.objects = 4;  // a box, a can, a bottle and a mug
  p.scenes = 1;
  p.views_per_scene = 2;
  p.training_views = 3;
  p.min_per_scene = 4;
  p.max_per_scene = 4;
  return p;
}

}  // namespace

TEST_CASE("c2f synth: the same seed writes the same bytes, another seed other scenes", "[synth]") {
  SynthParams p = small_params();
  const fs::path a = scratch("a"), b = scratch("b"), c = scratch("c");
  write_dataset(a.string(), p);
  write_dataset(b.string(), p);
  p.seed = 2;
  write_dataset(c.string(), p);
  std::size_t files = 0;
  for (const auto& e : fs::recursive_directory_iterator(a)) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), a);
    INFO(rel.string());
    REQUIRE(fs::exists(b / rel));
    CHECK(slurp(e.path()) == slurp(b / rel));
    ++files;
  }
  // per object 3 views + 3 poses + its mesh; 2 scene views x (cloud, ground truth); dataset.json
  CHECK(files == 4 * (3 * 2 + 1) + 2 * 2 + 1);
  CHECK(slurp(a / "scenes" / "scene_000_0.pcd") != slurp(c / "scenes" / "scene_000_0.pcd"));
  // writing again replaces an earlier data set, and refuses a folder that is not one
  p.scenes = 0;
  write_dataset(a.string(), p);
  CHECK(!fs::exists(a / "scenes" / "scene_000_0.pcd"));
  const fs::path other = scratch("other");
  fs::create_directories(other);
  std::ofstream(other / "notes.txt") << "mine";
  CHECK_THROWS_WITH(write_dataset(other.string(), p), Catch::Contains("not a c2f synth folder"));
  CHECK(fs::exists(other / "notes.txt"));
  fs::remove_all(other);
  for (const fs::path& d : {a, b, c}) fs::remove_all(d);
}

TEST_CASE("c2f synth: ground-truth poses put the meshes onto the rendered depth within 1 mm", "[synth]") {
  SynthParams p = small_params();
  p.sensor.noise = false;
  const fs::path out = scratch("gt");
  write_dataset(out.string(), p);
  std::map<std::string, Mesh> meshes;
  for (const auto& e : fs::directory_iterator(out / "meshes"))
    meshes.emplace(e.path().stem().string(), load_ply(e.path().string(), e.path().stem().string()));
  REQUIRE(meshes.size() == 4);
  std::size_t checked = 0;
  float worst = 0;
  for (const std::string v : {"scene_000_0", "scene_000_1"}) {
    std::ifstream js(out / "scenes" / (v + ".json"));
    const nlohmann::json gt = nlohmann::json::parse(js);
    const Pcd pcd = read_pcd(out / "scenes" / (v + ".pcd"));
    CHECK(pcd.width == 640);
    CHECK(pcd.height == 480);
    REQUIRE(gt["objects"].size() == 4);
    for (const auto& o : gt["objects"]) {
      const Mesh& m = meshes.at(o["object"].get<std::string>());
      const MeshDistance dist(m);
      const Eigen::Isometry3f T_model_scene(Eigen::Isometry3f(matrix(o["T_scene_model"])).inverse());
      const auto label = o["label"].get<std::uint32_t>();
      std::size_t n = 0;
      for (std::size_t i = 0; i < pcd.xyz.size(); i += 7)
        if (pcd.label[i] == label) {
          REQUIRE(pcd.xyz[i].allFinite());
          const float d = dist(T_model_scene * pcd.xyz[i]);
          worst = std::max(worst, d);
          ++n;
        }
      CHECK(n > 20);
      CHECK(o["visible_fraction"].get<double>() > 0.0);
      checked += n;
    }
  }
  INFO("points checked " << checked << ", largest distance " << worst * 1e3 << " mm");
  CHECK(checked > 500);
  CHECK(worst < 0.001f);
  // training views: the view pose takes the view's points onto the mesh as well
  for (const auto& [name, m] : meshes) {
    const MeshDistance dist(m);
    const Pcd view = read_pcd(out / "models" / name / "view_01.pcd");
    std::ifstream pose(out / "models" / name / "view_01.txt");
    Eigen::Matrix4f T;
    for (int i = 0; i < 16; ++i) pose >> T(i / 4, i % 4);
    const Eigen::Isometry3f T_model_view(Eigen::Isometry3f(T).inverse());
    std::size_t n = 0;
    float w = 0;
    for (std::size_t i = 0; i < view.xyz.size(); i += 5)
      if (view.xyz[i].allFinite()) {
        w = std::max(w, dist(T_model_view * view.xyz[i]));
        ++n;
      }
    INFO(name << ": " << n << " points, largest distance " << w * 1e3 << " mm");
    CHECK(n > 100);
    CHECK(w < 0.001f);
  }
  fs::remove_all(out);
}

TEST_CASE("c2f synth --laser: unorganized scans without colour, sub-millimetre spacing, on the meshes", "[synth]") {
  SynthParams p = small_params();
  p.views_per_scene = 1;
  p.sensor.noise = false;
  p.laser = true;
  p.laser_factor = 3;  // 0.5-0.7 mm apart at the scenes' distances
  const fs::path out = scratch("laser");
  write_dataset(out.string(), p);
  std::ifstream js(out / "scenes" / "scene_000_0.json");
  const nlohmann::json gt = nlohmann::json::parse(js);
  const Pcd pcd = read_pcd(out / "scenes" / "scene_000_0.pcd");
  CHECK(pcd.height == 1);  // unorganized: the finite points only
  CHECK(!pcd.colour);
  CHECK(gt["camera"]["width"].get<int>() == 3 * 640);
  REQUIRE(pcd.xyz.size() > 100000);
  Eigen::Matrix3Xf pts(3, Eigen::Index(pcd.xyz.size()));
  for (std::size_t i = 0; i < pcd.xyz.size(); ++i) pts.col(Eigen::Index(i)) = pcd.xyz[i];
  REQUIRE(pts.allFinite());
  // the spacing: the median distance to the nearest other point, on a sample
  const c2f::IndexedCloud<> cloud(pts);
  std::vector<float> nn;
  for (Eigen::Index i = 0; i < pts.cols(); i += 997) {
    std::size_t idx[2];
    float sq[2];
    if (c2f::traits::knn_search(cloud.index(), pts.col(i).data(), 2, idx, sq) == 2) nn.push_back(std::sqrt(sq[1]));
  }
  REQUIRE(nn.size() > 100);
  std::nth_element(nn.begin(), nn.begin() + std::ptrdiff_t(nn.size() / 2), nn.end());
  INFO("median spacing " << nn[nn.size() / 2] * 1e3 << " mm");
  CHECK(nn[nn.size() / 2] < 0.0008f);
  // the ground truth puts each mesh onto its labelled points
  REQUIRE(gt["objects"].size() == 4);
  for (const auto& o : gt["objects"]) {
    const Mesh m = load_ply((out / "meshes" / (o["object"].get<std::string>() + ".ply")).string(), "m");
    const MeshDistance dist(m);
    const Eigen::Isometry3f T_model_scene(Eigen::Isometry3f(matrix(o["T_scene_model"])).inverse());
    std::size_t n = 0;
    float worst = 0;
    for (std::size_t i = 0; i < pcd.xyz.size(); i += 13)
      if (pcd.label[i] == o["label"].get<std::uint32_t>()) {
        worst = std::max(worst, dist(T_model_scene * pcd.xyz[i]));
        ++n;
      }
    INFO(o["object"] << ": " << n << " points, largest distance " << worst * 1e3 << " mm");
    CHECK(n > 100);
    CHECK(worst < 0.001f);
  }
  fs::remove_all(out);
}

TEST_CASE("c2f synth --clutter: many small shapes on the table besides the objects, as many as fit", "[synth]") {
  SynthParams p = small_params();
  p.views_per_scene = 1;
  p.clutter = 60;
  p.min_visible = 0.0;  // the first layout: no redraws for the objects the clutter hides
  const fs::path out = scratch("clutter");
  write_dataset(out.string(), p);
  std::ifstream js(out / "scenes" / "scene_000_0.json");
  const nlohmann::json gt = nlohmann::json::parse(js);
  CHECK(gt["objects"].size() == 4);
  const std::size_t pieces = gt["distractors"].size();
  CHECK(pieces > 30);   // a distractor or two, and most of the clutter
  CHECK(pieces <= 62);  // no more than asked for
  const Pcd pcd = read_pcd(out / "scenes" / "scene_000_0.pcd");
  std::set<std::uint32_t> seen;
  for (std::uint32_t l : pcd.label)
    if (l >= 100) seen.insert(l);
  INFO(pieces << " shapes placed, " << seen.size() << " of them in view");
  CHECK(seen.size() > 20);
  fs::remove_all(out);
}

TEST_CASE("c2f synth: the sensor model adds depth noise growing with distance, and holes", "[synth]") {
  const Mesh wall = make_box("wall", 2.0f, 2.0f, 0.01f, 3);
  const Camera cam;
  SensorModel s;
  for (float z : {0.8f, 1.6f}) {
    Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
    T.linear() =
        Eigen::AngleAxisf(float(M_PI), Eigen::Vector3f::UnitX()).toRotationMatrix();  // top face towards the camera
    T.translation() = Eigen::Vector3f(0, 0, z + 0.01f);
    RenderBuffers b(cam.width, cam.height);
    render({{&wall, T, 1}}, cam, b);
    const RenderBuffers exact = b;
    apply_sensor(b, cam, s, 5);
    double sum_sq = 0;
    std::size_t n = 0, holes = 0;
    for (std::size_t k = 0; k < b.depth.size(); ++k) {
      if (!std::isfinite(exact.depth[k])) continue;
      if (!std::isfinite(b.depth[k])) {
        ++holes;
        continue;
      }
      sum_sq += double(b.depth[k] - exact.depth[k]) * double(b.depth[k] - exact.depth[k]);
      ++n;
    }
    const double rms = std::sqrt(sum_sq / double(n));
    const double sigma = s.sigma_base + s.sigma_quadratic * (z - 0.4) * (z - 0.4);
    const double step = z * z / (s.baseline * cam.fx) * s.disparity_step;  // quantisation step at z
    INFO("z " << z << ": rms " << rms * 1e3 << " mm, sigma " << sigma * 1e3 << " mm, step " << step * 1e3 << " mm");
    CHECK(rms > 0.8 * sigma);
    CHECK(rms < std::sqrt(sigma * sigma + step * step / 12) * 1.3);
    CHECK(double(holes) < 0.01 * double(n));  // a wall facing the camera: no grazing angle, no edge
  }
  // a surface seen at a grazing angle has holes: every pixel below the grazing cosine is lost
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.linear() = Eigen::AngleAxisf(float(M_PI) / 2 - 0.12f, Eigen::Vector3f::UnitX()).toRotationMatrix();
  T.translation() = Eigen::Vector3f(0, 0.3f, 1.0f);
  RenderBuffers b(cam.width, cam.height);
  render({{&wall, T, 1}}, cam, b);
  const RenderBuffers exact = b;
  apply_sensor(b, cam, s, 6);
  std::size_t grazing = 0, lost = 0;
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const std::size_t k = std::size_t(v) * std::size_t(cam.width) + std::size_t(u);
      if (!std::isfinite(exact.depth[k])) continue;
      const Eigen::Vector3f ray =
          Eigen::Vector3f((float(u) - cam.cx) / cam.fx, (float(v) - cam.cy) / cam.fy, 1).normalized();
      if (std::abs(exact.normal[k].dot(ray)) >= s.grazing_cosine) continue;
      ++grazing;
      lost += !std::isfinite(b.depth[k]);
    }
  CHECK(grazing > 1000);
  CHECK(lost == grazing);
}

TEST_CASE("c2f synth: LZF compression round-trips and compresses repeats", "[synth]") {
  std::string data;
  for (int i = 0; i < 5000; ++i) data += char(i % 7) + std::string(i % 13, char(i % 251));  // runs, repeats
  for (int i = 0; i < 3000; ++i) data.push_back(char((i * 2654435761u) >> 13));             // noise
  const std::string packed = lzf_compress(data);
  CHECK(packed.size() < data.size() * 3 / 4);
  const std::string same(100000, 'x');
  CHECK(lzf_compress(same).size() < same.size() / 80);  // 3 bytes per reference of at most 264
  CHECK(lzf_decompress(lzf_compress(same), same.size()) == same);
  CHECK(lzf_decompress(packed, data.size()) == data);
  CHECK(lzf_decompress(lzf_compress("ab"), 2) == "ab");
  CHECK(lzf_compress("").empty());
}

TEST_CASE("c2f synth: symmetry of the generated shapes", "[synth]") {
  CHECK(detect_symmetry(make_box("b", 0.19f, 0.07f, 0.26f, 1)).order == 2);
  CHECK(detect_symmetry(make_box("b", 0.08f, 0.08f, 0.2f, 1)).order == 4);
  CHECK(detect_symmetry(make_can("c", 0.03f, 0.1f, 1)).order == -1);
  CHECK(detect_symmetry(make_bottle("c", 0.03f, 0.2f, 1)).order == -1);
  CHECK(detect_symmetry(make_mug("m", 0.04f, 0.1f, 1)).order == 0);
}

TEST_CASE("c2f synth: OBJ and PLY meshes are read, bad ones refused", "[synth]") {
  const fs::path dir = scratch("meshes");
  fs::create_directories(dir / "quad");
  {
    std::ofstream o(dir / "quad" / "quad.obj");
    o << "# a unit square as one quad, UVs, negative indices\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 "
         "1\nvt 0 1\n"
      << "f -4/-4 -3/-3 -2/-2 -1/-1\n";
  }
  const Mesh q = load_obj((dir / "quad" / "quad.obj").string(), "quad");
  CHECK(q.faces.size() == 2);
  CHECK(q.uvs.size() == 2);
  CHECK(q.area() == Approx(1.0));
  // ascii PLY round trip through save_ply, and binary little-endian
  const Mesh can = make_can("can", 0.03f, 0.1f, 4);
  save_ply(can, (dir / "can.ply").string());
  const Mesh back = load_ply((dir / "can.ply").string(), "can");
  CHECK(back.vertices.size() == can.vertices.size());
  CHECK(back.faces.size() == can.faces.size());
  CHECK(back.area() == Approx(can.area()).epsilon(1e-4));
  {
    std::ofstream o(dir / "tri.ply", std::ios::binary);
    o << "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float "
         "z\n"
      << "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
    const float v[9] = {0, 0, 0, 2, 0, 0, 0, 2, 0};
    o.write(reinterpret_cast<const char*>(v), sizeof v);
    const unsigned char n = 3;
    const int f[3] = {0, 1, 2};
    o.write(reinterpret_cast<const char*>(&n), 1);
    o.write(reinterpret_cast<const char*>(f), sizeof f);
  }
  CHECK(load_ply((dir / "tri.ply").string(), "tri").area() == Approx(2.0));
  const std::vector<Mesh> all = load_mesh_folder(dir.string());
  REQUIRE(all.size() == 3);  // can.ply, quad/ (folder), tri.ply, sorted by name
  CHECK(all[0].name == "can");
  CHECK(all[1].name == "quad");
  {
    std::ofstream o(dir / "bad.obj");
    o << "v 0 0 0\nf 1 2 3\n";
  }
  CHECK_THROWS_WITH(load_obj((dir / "bad.obj").string(), "bad"), Catch::Contains("out of range"));
  CHECK_THROWS_WITH(load_obj((dir / "none.obj").string(), "none"), Catch::Contains("no such file"));
  CHECK_THROWS_WITH(load_mesh_folder((dir / "nothing").string()), Catch::Contains("no such folder"));
  fs::remove_all(dir);
}

TEST_CASE("c2f synth: the YCB meshes of ../shared/data are read", "[synth][data]") {
  const fs::path ycb = fs::path(C2F_SOURCE_DIR) / ".." / "shared" / "data" / "ycb_meshes";
  if (!fs::exists(ycb)) {
    WARN("../shared/data/ycb_meshes absent: skipped");
    return;
  }
  const std::vector<Mesh> meshes = load_mesh_folder(ycb.string());
  CHECK(meshes.size() == 10);
  for (const Mesh& m : meshes) {
    INFO(m.name);
    CHECK(m.faces.size() == 15728);
    CHECK(m.uvs.size() == m.faces.size());
    const Eigen::Vector3f size = m.bounds().sizes();
    CHECK(size.maxCoeff() > 0.05f);  // metres: every object is between 5 and 30 cm
    CHECK(size.maxCoeff() < 0.30f);
  }
}
