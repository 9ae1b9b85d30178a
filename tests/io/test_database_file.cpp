// The database file: round trip, and refusal of truncated, corrupted and foreign files.
#include <catch2/catch.hpp>
#include <cstring>

#include <filesystem>
#include <fstream>
#include <limits>

#include "../examples/common/synthetic_scene.hpp"
#include "c2f/c2f.hpp"
#include "c2f/io/database_file.hpp"
#include "test_helpers.hpp"

using namespace c2f;
namespace fs = std::filesystem;

namespace {
TrainedModels sample_models() {
  TrainedModels m;
  m.metadata = R"({"descriptor":"test"})";
  for (int o = 0; o < 2; ++o) {
    TrainedObject obj;
    obj.name = "object_" + std::to_string(o);
    for (int s = 0; s < 2; ++s) {
      TrainedSurface ts;
      ts.keypoints.points = Eigen::Matrix3Xf::Random(3, 20 + s);
      ts.keypoints.normals = Eigen::Matrix3Xf::Random(3, 20 + s);
      ts.descriptors = DescriptorMatrix::Random(20 + s, 8);
      obj.surfaces.push_back(ts);
    }
    obj.dense.points = Eigen::Matrix3Xf::Random(3, 50);
    obj.dense.normals = Eigen::Matrix3Xf::Random(3, 50);
    m.objects.push_back(obj);
  }
  return m;
}
/// sample_models() with an extra descriptor type on the second object only: 5-dimensional rows of its view 7.
TrainedModels sample_models_with_extra_type() {
  TrainedModels m = sample_models();
  m.extra_types = {"extra"};
  m.objects[1].extra = {{m.objects[1].surfaces[0]}};
  m.objects[1].extra[0][0].descriptors = DescriptorMatrix::Random(20, 5);
  m.objects[1].extra[0][0].view = 7;
  return m;
}
/// A database file's path in a fresh scratch folder `name`.
std::string scratch_database(const std::string& name) {
  const fs::path dir = test::scratch(name);
  fs::create_directories(dir);
  return (dir / "db.c2f").string();
}
std::vector<char> bytes(const std::string& f) {
  std::ifstream in(f, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write(const std::string& f, const std::vector<char>& b) {
  std::ofstream(f, std::ios::binary | std::ios::trunc).write(b.data(), std::streamsize(b.size()));
}
}  // namespace

TEST_CASE("database files round-trip and refuse truncation, corruption and foreign files", "[io]") {
  const fs::path dir = test::scratch("db_file");
  fs::create_directories(dir);
  const std::string file = (dir / "db.c2f").string();
  const TrainedModels m = sample_models();
  save_trained_models(file, m);
  CHECK_FALSE(fs::exists(file + ".tmp"));
  const TrainedModels r = load_trained_models(file);
  CHECK(r.metadata == m.metadata);
  REQUIRE(r.objects.size() == 2);
  CHECK(r.objects[1].name == "object_1");
  CHECK(r.objects[1].surfaces[1].descriptors == m.objects[1].surfaces[1].descriptors);
  CHECK(r.objects[0].surfaces[0].keypoints.points == m.objects[0].surfaces[0].keypoints.points);
  CHECK(r.objects[0].dense.normals == m.objects[0].dense.normals);
  CHECK(r.objects[0].dense_colours.cols() == 0);  // none given, none read
  {  // the dense model's colours round-trip; a count other than the points' is refused
    TrainedModels c = sample_models();
    c.objects[1].dense_colours = (Eigen::Matrix3Xf::Random(3, 50).array() * 0.5f + 0.5f).matrix();
    save_trained_models(file, c);
    const TrainedModels y = load_trained_models(file);
    CHECK(y.objects[0].dense_colours.cols() == 0);
    CHECK(y.objects[1].dense_colours == c.objects[1].dense_colours);
    c.objects[1].dense_colours.resize(3, 49);
    CHECK_THROWS_WITH(save_trained_models(file, c), Catch::Contains("49 colours"));
    save_trained_models(file, m);
  }
  FeatureDatabaseBuilder b;
  r.add_to(b);
  CHECK(b.num_surfaces() == 4);
  CHECK(r.extra_types.empty());
  {  // an extra descriptor type (SIFT beside SHOT) round-trips too
    TrainedModels x = sample_models();
    x.extra_types = {"sift"};
    x.objects[1].extra = {{x.objects[0].surfaces[0]}};  // object 0 has none of that type
    x.objects[1].extra[0][0].view = 1;                  // computed from object 1's second view
    save_trained_models(file, x);
    const TrainedModels y = load_trained_models(file);
    REQUIRE(y.extra_types == std::vector<std::string>{"sift"});
    REQUIRE(y.objects[0].extra.size() == 1);
    CHECK(y.objects[0].extra[0].empty());
    REQUIRE(y.objects[1].extra.size() == 1);
    REQUIRE(y.objects[1].extra[0].size() == 1);
    CHECK(y.objects[1].extra[0][0].descriptors == x.objects[0].surfaces[0].descriptors);
    CHECK(y.objects[1].extra[0][0].view == 1);
    FeatureDatabaseBuilder e;
    y.add_extra_to(e, 0);
    CHECK(e.num_objects() == 2);
    CHECK(e.num_surfaces() == 1);
    const auto edb = e.build<BruteForceIndex>();
    CHECK(edb.surface(0).object == 1);
    CHECK(edb.surface(0).view == 1);  // the view it names, not its position (0)
    x.objects[0].extra = {{}, {}};
    CHECK_THROWS_WITH(save_trained_models(file, x), Catch::Contains("extra descriptor types"));
    save_trained_models(file, m);
  }

  {  // a version-1 file (no extra descriptor types, no view numbers), written here by its layout, still loads
    c2f::detail::Writer w;
    w.str(m.metadata);
    w.pod(std::uint32_t(m.objects.size()));
    for (const auto& o : m.objects) {
      w.str(o.name);
      w.pod(std::uint32_t(o.surfaces.size()));
      for (const auto& sf : o.surfaces) {
        w.pod(std::uint32_t(sf.keypoints.points.cols()));
        w.pod(std::uint32_t(sf.descriptors.cols()));
        w.floats(sf.keypoints.points.data(), std::size_t(sf.keypoints.points.size()));
        w.floats(sf.keypoints.normals.data(), std::size_t(sf.keypoints.normals.size()));
        w.floats(sf.descriptors.data(), std::size_t(sf.descriptors.size()));
      }
      c2f::detail::write_cloud(w, o.dense);
    }
    std::vector<char> v1(c2f::detail::db_magic, c2f::detail::db_magic + 8);
    const std::uint32_t version = 1;
    const std::uint64_t size = w.buf.size(), sum = c2f::detail::fnv1a64(w.buf.data(), w.buf.size());
    v1.insert(v1.end(), reinterpret_cast<const char*>(&version), reinterpret_cast<const char*>(&version) + 4);
    v1.insert(v1.end(), reinterpret_cast<const char*>(&size), reinterpret_cast<const char*>(&size) + 8);
    v1.insert(v1.end(), reinterpret_cast<const char*>(&sum), reinterpret_cast<const char*>(&sum) + 8);
    v1.insert(v1.end(), w.buf.begin(), w.buf.end());
    write(file, v1);
    const TrainedModels old = load_trained_models(file);
    CHECK(old.objects.size() == 2);
    CHECK(old.extra_types.empty());
    CHECK(old.objects[1].surfaces[1].view == -1);
    CHECK(old.objects[1].surfaces[1].descriptors == m.objects[1].surfaces[1].descriptors);
    save_trained_models(file, m);
  }
  const std::vector<char> good = bytes(file);
  std::vector<char> bad = good;
  bad[bad.size() / 2] ^= 0x5a;
  write(file, bad);
  CHECK_THROWS_WITH(load_trained_models(file), Catch::Contains("checksum mismatch"));
  write(file, std::vector<char>(good.begin(), good.end() - 17));
  CHECK_THROWS_WITH(load_trained_models(file), Catch::Contains("truncated"));
  write(file, std::vector<char>(good.begin(), good.begin() + 12));
  CHECK_THROWS_WITH(load_trained_models(file), Catch::Contains("truncated header"));
  write(file, {'P', 'K', 3, 4, 0, 0, 0, 0, 0, 0});
  CHECK_THROWS_WITH(load_trained_models(file), Catch::Contains("not a c2f database"));
  bad = good;
  bad[8] = 9;  // version
  write(file, bad);
  CHECK_THROWS_WITH(load_trained_models(file), Catch::Contains("format version 9"));
  CHECK_THROWS_WITH(load_trained_models((dir / "missing.c2f").string()), Catch::Contains("no such file"));
}

namespace {
/// A database file's bytes around `payload`, with its size and checksum right (as the fuzzer makes them).
std::vector<char> database_bytes(const std::vector<char>& payload) {
  std::vector<char> b(c2f::detail::db_magic, c2f::detail::db_magic + 8);
  const std::uint32_t version = c2f::detail::db_version;
  const std::uint64_t size = payload.size(),
                      sum = c2f::detail::payload_checksum(payload.data(), payload.size(), version);
  b.insert(b.end(), reinterpret_cast<const char*>(&version), reinterpret_cast<const char*>(&version) + 4);
  b.insert(b.end(), reinterpret_cast<const char*>(&size), reinterpret_cast<const char*>(&size) + 8);
  b.insert(b.end(), reinterpret_cast<const char*>(&sum), reinterpret_cast<const char*>(&sum) + 8);
  b.insert(b.end(), payload.begin(), payload.end());
  return b;
}
template <class T>
void put(std::vector<char>& b, T v) {
  b.insert(b.end(), reinterpret_cast<const char*>(&v), reinterpret_cast<const char*>(&v) + sizeof(T));
}
}  // namespace

TEST_CASE("a small database claiming huge records is refused before anything is allocated", "[io][untrusted]") {
  // metadata "", no extra types, one object "o" with one surface of n = 2^32 - 1 keypoints of 2^30 dimensions:
  // n * (6 + dim) * 4 wraps around 64 bits to a small number, which a product check would let through
  std::vector<char> p;
  put(p, std::uint32_t(0));  // metadata
  put(p, std::uint32_t(0));  // extra types
  put(p, std::uint32_t(1));  // objects
  put(p, std::uint32_t(1)), p.push_back('o');
  put(p, std::uint32_t(1));  // surfaces
  put(p, std::int64_t(0));   // view
  put(p, std::uint32_t(0xffffffffu)), put(p, std::uint32_t(1u << 16));
  p.resize(p.size() + 200, '\0');
  const std::vector<char> b = database_bytes(p);
  CHECK_THROWS_WITH(parse_trained_models(b.data(), b.size(), "small.c2f"),
                    Catch::Contains("small.c2f") && Catch::Contains("run past the end"));
  // a dimension of 2^30 is refused as such
  std::vector<char> q(p.begin(), p.begin() + std::ptrdiff_t(p.size() - 200 - 8));
  put(q, std::uint32_t(3)), put(q, std::uint32_t(1u << 30));
  const std::vector<char> c = database_bytes(q);
  CHECK_THROWS_WITH(parse_trained_models(c.data(), c.size(), "wide.c2f"), Catch::Contains("1073741824-dimensional"));
  // a dense model of 2^32 - 1 points in a few bytes
  std::vector<char> d(p.begin(), p.begin() + std::ptrdiff_t(p.size() - 200 - 8 - 8 - 4));
  put(d, std::uint32_t(0));            // no surfaces
  put(d, std::uint32_t(0xffffffffu));  // dense points
  const std::vector<char> e = database_bytes(d);
  CHECK_THROWS_WITH(parse_trained_models(e.data(), e.size(), "dense.c2f"), Catch::Contains("run past the end"));
}

TEST_CASE("a database write that fails leaves no .tmp behind", "[io][untrusted]") {
  const fs::path dir = test::scratch("db_tmp");
  fs::create_directories(dir / "taken");
  fs::create_directories(dir / "taken" / "full");  // a non-empty folder where the file should go: the rename fails
  const std::string target = (dir / "taken").string();
  CHECK_THROWS_WITH(save_trained_models(target, sample_models()), Catch::Contains("cannot rename"));
  CHECK_FALSE(fs::exists(target + ".tmp"));
  CHECK(fs::is_directory(target));
}

TEST_CASE("stored graphs round-trip with the database; one per known descriptor type", "[io][graph_index]") {
  const std::string file = scratch_database("db_graph");
  TrainedModels m = sample_models();
  m.graphs.push_back({0, {1, 2, 3, 250}});  // opaque here: GraphIndex::load checks the bytes
  save_trained_models(file, m);
  const TrainedModels r = load_trained_models(file);
  REQUIRE(r.graphs.size() == 1);
  REQUIRE(r.graph(0) != nullptr);
  CHECK(r.graph(0)->bytes == std::vector<std::uint8_t>{1, 2, 3, 250});
  CHECK(r.graph(1) == nullptr);
  // the rows a graph is over: every surface's descriptors in the order the database builder merges them
  std::vector<float> merged;
  CHECK(r.with_merged_rows(0, [&](DescriptorView v) {
    CHECK(v.rows() == 20 + 21 + 20 + 21);
    merged.assign(v.data(), v.data() + v.size());
  }));
  FeatureDatabaseBuilder b;
  r.add_to(b);
  const auto db = b.build<BruteForceIndex>();
  CHECK(std::equal(merged.begin(), merged.end(), db.descriptors().data()));
  CHECK_FALSE(r.with_merged_rows(1, [](DescriptorView) { FAIL("no extra type"); }));
  // a graph of a type the models do not have, or two of one type, is not written
  m.graphs.push_back({1, {}});
  CHECK_THROWS_WITH(save_trained_models(file, m), Catch::Contains("stored graph of descriptor type 1"));
  m.graphs.back().type = 0;
  CHECK_THROWS_WITH(save_trained_models(file, m), Catch::Contains("two of one type"));
  // nor read: the last bytes of the file are the graph's type, its size and its 4 bytes; type 1 is unknown
  const std::vector<char> raw = bytes(file);  // the file written first (the failed saves wrote nothing)
  std::vector<char> payload(raw.begin() + 28, raw.end());
  const std::uint32_t unknown = 1;
  std::memcpy(payload.data() + payload.size() - 4 - 8 - 4, &unknown, 4);
  CHECK_THROWS_WITH(parse_trained_models(database_bytes(payload).data(), payload.size() + 28, "x.c2f"),
                    Catch::Contains("stored graph of descriptor type 1"));
}

TEST_CASE("a database file's rows merged from the mapped file give the database TrainedModels::add_to gives",
          "[io][database]") {
  const std::string file = scratch_database("db_in_place");
  const TrainedModels m = sample_models_with_extra_type();
  save_trained_models(file, m);
  const detail::MappedFile f(file);
  detail::RowsInPlace rows;
  const TrainedModels r = detail::parse_trained_models(f.data(), f.size(), file, &rows);
  REQUIRE(rows.size() == 2);
  REQUIRE(rows[0].size() == 2);
  CHECK(r.objects[1].surfaces[1].descriptors.rows() == 0);  // left in the file ...
  CHECK(r.objects[1].surfaces[1].descriptors.cols() == 8);
  CHECK(std::memcmp(rows[0][1][1], m.objects[1].surfaces[1].descriptors.data(), 21 * 8 * sizeof(float)) == 0);
  CHECK(rows[1][0].empty());  // ... where each surface's rows begin
  REQUIRE(rows[1][1].size() == 1);
  CHECK(std::memcmp(rows[1][1][0], m.objects[1].extra[0][0].descriptors.data(), 20 * 5 * sizeof(float)) == 0);
  auto in_place = [&](std::size_t type) {
    FeatureDatabaseBuilder b;
    detail::add_rows_in_place(r, type, rows, b);
    return b.build<BruteForceIndex>();
  };
  for (std::size_t type : {0, 1}) {
    FeatureDatabaseBuilder copied;
    type == 0 ? m.add_to(copied) : m.add_extra_to(copied, 0);
    const auto a = copied.build<BruteForceIndex>();
    const auto b = in_place(type);
    CHECK(a.descriptors() == b.descriptors());
    CHECK(a.points() == b.points());
    CHECK(a.normals() == b.normals());
    REQUIRE(a.num_surfaces() == b.num_surfaces());
    for (std::size_t s = 0; s < a.num_surfaces(); ++s) {
      CHECK(a.surface(s).object == b.surface(s).object);
      CHECK(a.surface(s).view == b.surface(s).view);
      CHECK(a.surface(s).first == b.surface(s).first);
      CHECK(a.surface(s).count == b.surface(s).count);
    }
    for (std::size_t row = 0; row < a.size(); ++row) CHECK(a.surface_of(row) == b.surface_of(row));
  }
  {  // rows in place beside rows moved and copied in one builder: merged in the order added
    FeatureDatabaseBuilder mixed;
    const std::size_t id = mixed.add_object("mixed");
    const TrainedSurface& s0 = m.objects[0].surfaces[0];
    const TrainedSurface& s1 = m.objects[0].surfaces[1];
    mixed.add_surface(id, s0.keypoints, s0.descriptors);                    // copied
    mixed.add_surface_rows(id, s1.keypoints, rows[0][0][1], 21, 8);         // in place
    mixed.add_surface(id, s0.keypoints, DescriptorMatrix(s0.descriptors));  // moved
    const auto db = mixed.build<BruteForceIndex>();
    REQUIRE(db.size() == 61);
    CHECK(db.descriptors().topRows(20) == s0.descriptors);
    CHECK(db.descriptors().middleRows(20, 21) == s1.descriptors);
    CHECK(db.descriptors().bottomRows(20) == s0.descriptors);
    CHECK(db.surface(1).first == 20);
    CHECK(db.surface(2).first == 41);
  }
  // rows read at build(): a NaN among them is refused there, naming the object
  DescriptorMatrix bad = DescriptorMatrix::Random(20, 8);
  bad(3, 2) = std::numeric_limits<float>::quiet_NaN();
  FeatureDatabaseBuilder b;
  b.add_surface_rows(b.add_object("cup"), m.objects[0].surfaces[0].keypoints, bad.data(), 20, 8);
  CHECK_THROWS_WITH(b.build<BruteForceIndex>(),
                    Catch::Contains("descriptor 3") && Catch::Contains("'cup'") && Catch::Contains("NaN"));
  CHECK(b.num_surfaces() == 0);  // left empty, not half built
  CHECK(b.num_objects() == 0);
  FeatureDatabaseBuilder c;  // counts and dimensions are checked when the surface is added
  CHECK_THROWS_WITH(c.add_surface_rows(c.add_object("cup"), m.objects[0].surfaces[0].keypoints, bad.data(), 19, 8),
                    Catch::Contains("add_surface_rows") && Catch::Contains("20 points but descriptors has 19 rows"));
  CHECK(c.num_surfaces() == 0);
}

namespace {
/// A closed cylinder (radius 3 cm, 10 cm high) with outward normals: a model with an axis of revolution.
PointNormalCloud cylinder_model() {
  PointNormalCloud c;
  std::vector<Eigen::Vector3f> p, n;
  for (int i = 0; i < 60; ++i)
    for (int k = 0; k < 20; ++k) {
      const float a = 6.2831853f * float(i) / 60.0f;
      p.emplace_back(0.03f * std::cos(a), 0.03f * std::sin(a), 0.005f * float(k));
      n.emplace_back(std::cos(a), std::sin(a), 0.0f);
    }
  for (int i = 0; i < 60; ++i)
    for (int k = 1; k < 6; ++k)
      for (const float z : {0.0f, 0.095f}) {
        const float a = 6.2831853f * float(i) / 60.0f, r = 0.005f * float(k);
        p.emplace_back(r * std::cos(a), r * std::sin(a), z);
        n.emplace_back(0.0f, 0.0f, z > 0.0f ? 1.0f : -1.0f);
      }
  c.points.resize(3, Eigen::Index(p.size()));
  c.normals.resize(3, Eigen::Index(p.size()));
  for (std::size_t i = 0; i < p.size(); ++i)
    c.points.col(Eigen::Index(i)) = p[i], c.normals.col(Eigen::Index(i)) = n[i];
  return c;
}
}  // namespace

TEST_CASE("format 5: each type's rows are one aligned block, which a database keeps as a view of the mapped file",
          "[io][database]") {
  const std::string file = scratch_database("db_view");
  const TrainedModels m = sample_models_with_extra_type();
  save_trained_models(file, m);
  std::vector<FeatureDatabase<BruteForceIndex>> dbs;
  const char* begin = nullptr;
  std::size_t size = 0;
  {
    auto f = std::make_shared<const detail::MappedFile>(file);
    begin = f->data(), size = f->size();
    detail::RowsInPlace rows;
    const TrainedModels r = detail::parse_trained_models(f->data(), f->size(), file, &rows);
    for (std::size_t type : {0, 1}) {
      FeatureDatabaseBuilder b;
      detail::add_rows_in_place(r, type, rows, b);
      b.keep_rows_in_place(f);
      dbs.push_back(b.build<BruteForceIndex>());
    }
  }  // the databases hold the mapping
  for (std::size_t type : {0, 1}) {
    FeatureDatabaseBuilder copied;
    type == 0 ? m.add_to(copied) : m.add_extra_to(copied, 0);
    const auto a = copied.build<BruteForceIndex>();
    const FeatureDatabase<BruteForceIndex>& v = dbs[type];
    const char* at = reinterpret_cast<const char*>(v.descriptors().data());
    CHECK(at >= begin);  // a view of the file's bytes, not a copy
    CHECK(at + v.size() * v.dim() * sizeof(float) <= begin + size);
    CHECK(std::uintptr_t(at - begin) % detail::db_row_alignment == 0);
    CHECK(a.descriptors() == v.descriptors());
    CHECK(a.points() == v.points());
    const float q0 = m.objects[1].surfaces[0].descriptors(3, 0);
    if (type == 0) CHECK(v.descriptor(20 + 21 + 3)[0] == q0);  // object 1, surface 0, row 3
    std::size_t idx = 0;
    float d = 0;
    v.index().knn_search(a.descriptor(7), 1, &idx, &d);
    CHECK(idx == 7);
  }
  {  // rows in place that are not one block (a surface added twice) are copied, owner or not
    auto f = std::make_shared<const detail::MappedFile>(file);
    detail::RowsInPlace rows;
    const TrainedModels r = detail::parse_trained_models(f->data(), f->size(), file, &rows);
    FeatureDatabaseBuilder b;
    const std::size_t id = b.add_object("twice");
    const TrainedSurface& s = r.objects[0].surfaces[0];
    b.add_surface_rows(id, s.keypoints, rows[0][0][0], 20, 8);
    b.add_surface_rows(id, s.keypoints, rows[0][0][0], 20, 8);
    b.keep_rows_in_place(f);
    const auto db = b.build<BruteForceIndex>();
    const char* at = reinterpret_cast<const char*>(db.descriptors().data());
    CHECK((at < f->data() || at >= f->data() + f->size()));
    CHECK(db.descriptors().topRows(20) == m.objects[0].surfaces[0].descriptors);
    CHECK(db.descriptors().bottomRows(20) == m.objects[0].surfaces[0].descriptors);
  }
  {  // a NaN among the rows is refused when the file is written (format 5 never holds one)
    TrainedModels bad = sample_models();
    bad.objects[1].surfaces[1].descriptors(4, 4) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_WITH(save_trained_models(file, bad), Catch::Contains("'object_1'") && Catch::Contains("NaN"));
  }
}

TEST_CASE(
    "format 5: PPF tables and revolution axes made at training load, and a Recognizer uses them only where "
    "its parameters are theirs",
    "[io][database][ppf]") {
  const std::string file = scratch_database("db_structures");
  TrainedModels m = sample_models();
  m.objects[0].dense = cylinder_model();
  m.objects[1].dense = cylinder_model();
  std::vector<IndexedCloud<KdTreeIndex>> clouds;
  std::vector<double> diameters;
  for (const TrainedObject& o : m.objects) {
    clouds.emplace_back(o.dense.points, o.dense.normals);
    diameters.push_back(approximate_diameter(o.dense.points));
  }
  clouds[1] = IndexedCloud<KdTreeIndex>(m.objects[1].dense.points);  // a model without normals: neither structure
  m.structures = make_model_structures(clouds, diameters, true, PpfParams{}, RevolutionParams{}, 2);
  REQUIRE(m.structures.ppf.size() == 2);
  REQUIRE(m.structures.ppf[0].num_pairs() > 0);
  CHECK(m.structures.ppf[1].size() == 0);
  REQUIRE(m.structures.axes.size() == 2);
  CHECK(m.structures.axes[0].found);
  CHECK(m.structures.axes[0].direction.cwiseAbs().isApprox(Eigen::Vector3f::UnitZ(), 1e-3f));
  save_trained_models(file, m);
  const TrainedModels r = load_trained_models(file);
  REQUIRE(r.structures.ppf.size() == 2);
  const PpfModel &a = m.structures.ppf[0], &b = r.structures.ppf[0];
  CHECK(b.diameter() == a.diameter());
  CHECK(b.step() == a.step());
  CHECK(b.sampled_points() == a.sampled_points());
  CHECK(b.sampled_normals() == a.sampled_normals());
  REQUIRE(b.num_pairs() == a.num_pairs());
  CHECK(std::memcmp(a.entries(), b.entries(), a.num_pairs() * sizeof(PpfModel::Entry)) == 0);
  CHECK(r.structures.ppf[1].size() == 0);
  REQUIRE(r.structures.axes.size() == 2);
  CHECK(r.structures.axes[0].point == m.structures.axes[0].point);
  CHECK(r.structures.axes[0].min_overlap == m.structures.axes[0].min_overlap);
  CHECK(r.structures.revolution.turns == RevolutionParams{}.turns);
  // the loaded table votes as the one made here
  const Eigen::Matrix3Xf scene = m.objects[0].dense.points.colwise() + Eigen::Vector3f(0.1f, 0.0f, 0.5f);
  const auto ha = a.hypotheses(scene, m.objects[0].dense.normals), hb = b.hypotheses(scene, m.objects[0].dense.normals);
  REQUIRE(ha.size() == hb.size());
  REQUIRE(!ha.empty());
  CHECK(ha[0].T_scene_model == hb[0].T_scene_model);
  CHECK(ha[0].votes == hb[0].votes);
  {  // read in place (as SceneRecognizer reads a mapped file): the pairs are the file's bytes, the votes the same
    PpfModel c;
    {
      const auto f = std::make_shared<const detail::MappedFile>(file);
      detail::RowsInPlace rows;
      const TrainedModels v = detail::parse_trained_models(f->data(), f->size(), file, &rows, 2, f);
      c = v.structures.ppf[0];
      const char* at = reinterpret_cast<const char*>(c.entries());
      CHECK(at >= f->data());
      CHECK(at + c.num_pairs() * sizeof(PpfModel::Entry) <= f->data() + f->size());
    }  // the table keeps the mapping
    REQUIRE(c.num_pairs() == a.num_pairs());
    CHECK(std::memcmp(a.entries(), c.entries(), a.num_pairs() * sizeof(PpfModel::Entry)) == 0);
    const auto hc = c.hypotheses(scene, m.objects[0].dense.normals);
    REQUIRE(hc.size() == ha.size());
    CHECK(hc[0].T_scene_model == ha[0].T_scene_model);
  }

  // a Recognizer takes them where its parameters are theirs: an axis moved by hand shows which it uses
  auto make_db = [&] {
    FeatureDatabaseBuilder fb;
    r.add_to(fb);
    return fb.build<BruteForceIndex>();
  };
  ModelStructures moved = r.structures;
  moved.axes[0].point += Eigen::Vector3f(0.0f, 0.0f, 0.25f);
  RecognizerParams p;
  p.ppf_candidates = 1;
  const std::vector<PointNormalCloud> dense = r.dense_models();
  const Recognizer<BruteForceIndex> used(make_db(), dense, p, moved);
  CHECK(used.revolution_axis(0).point == moved.axes[0].point);
  RecognizerParams other = p;
  other.revolution.tolerance *= 1.5f;  // another axis search: made again
  const Recognizer<BruteForceIndex> again(make_db(), dense, other, moved);
  CHECK_FALSE(again.revolution_axis(0).point == moved.axes[0].point);
  CHECK(again.revolution_axis(0).found);
  RecognizerParams fewer = p;
  fewer.revolution.min_overlap = 1.0;  // only whether the axis counts changes: the stored one, not found
  const Recognizer<BruteForceIndex> strict(make_db(), dense, fewer, moved);
  CHECK(strict.revolution_axis(0).point == moved.axes[0].point);
  CHECK(strict.revolution_axis(0).found == (moved.axes[0].min_overlap >= 1.0));
  const std::vector<double> tabled = {diameters[0], 0.0};  // object 1 (no normals) has no table
  CHECK(r.structures.ppf_fits(PpfParams{}, tabled));
  CHECK_FALSE(r.structures.ppf_fits(PpfParams{}, diameters));  // a table missing where one would be made
  PpfParams steps;
  steps.angle_steps = 20;
  CHECK_FALSE(r.structures.ppf_fits(steps, tabled));
  CHECK_FALSE(r.structures.ppf_fits(PpfParams{}, {diameters[0] * 1.01, 0.0}));
  CHECK(r.structures.ppf_fits(PpfParams{}, {diameters[0] * (1 + 1e-7), 0.0}));  // float rounding

  // parts that cannot be a table are refused
  const std::vector<PpfModel::Entry> all(a.entries(), a.entries() + a.num_pairs());
  std::vector<PpfModel::Entry> e = all;
  std::swap(e.front(), e.back());
  CHECK_THROWS_WITH(PpfModel(PpfParams{}, a.diameter(), a.sampled_points(), a.sampled_normals(), e),
                    Catch::Contains("out of order"));
  e = all;
  e[5].ref = std::uint32_t(a.size());
  CHECK_THROWS_WITH(PpfModel(PpfParams{}, a.diameter(), a.sampled_points(), a.sampled_normals(), e),
                    Catch::Contains("pair 5"));
  e = all;
  e[9].alpha = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(PpfModel(PpfParams{}, a.diameter(), a.sampled_points(), a.sampled_normals(), e),
                    Catch::Contains("pair 9"));
  ModelStructures wrong = m.structures;
  wrong.axes.pop_back();
  TrainedModels w = m;
  w.structures = wrong;
  CHECK_THROWS_WITH(save_trained_models(file, w), Catch::Contains("1 axes for 2 objects"));
}

TEST_CASE("format 5's checksum is the same on any number of threads and changes with any one word", "[io]") {
  std::vector<char> b((std::size_t(1) << 22) * 3 + 1234);  // three whole chunks and a short one
  std::uint32_t x = 12345;
  for (char& c : b) c = char((x = x * 1103515245u + 12345u) >> 24);
  const std::uint64_t one = detail::payload_checksum(b.data(), b.size(), 5, 1);
  CHECK(detail::payload_checksum(b.data(), b.size(), 5, 2) == one);
  CHECK(detail::payload_checksum(b.data(), b.size(), 5, 0) == one);
  CHECK(detail::payload_checksum(b.data(), b.size(), 4) != one);  // version 4's sum is another
  for (const std::size_t at : {std::size_t(0), (std::size_t(1) << 22) - 1, std::size_t(1) << 22, b.size() - 1}) {
    b[at] = char(b[at] ^ 1);
    CHECK(detail::payload_checksum(b.data(), b.size(), 5, 2) != one);
    b[at] = char(b[at] ^ 1);
  }
  CHECK(detail::payload_checksum(b.data(), b.size() - 1, 5, 2) != one);  // the length counts
  CHECK(detail::payload_checksum(b.data(), 0, 5, 2) == detail::payload_checksum(b.data(), 0, 5, 1));
}

TEST_CASE("the graph's 8-bit codes round half up and clamp, NaN to 0, as the branching form did", "[io][graph_index]") {
  detail::CodeBook book;
  book.lo = -0.25f;
  book.scale = 255.0f / 1.5f;
  std::vector<float> x;
  for (int k = -300; k <= 600; ++k) x.push_back(book.lo + (float(k) * 0.5f) / book.scale);  // ties at every half step
  std::uint32_t r = 7;
  for (int i = 0; i < 20000; ++i)
    x.push_back(-0.5f + 2.0f * float((r = r * 1664525u + 1013904223u) >> 8) / 16777216.0f);
  x.push_back(std::numeric_limits<float>::quiet_NaN());
  x.push_back(std::numeric_limits<float>::infinity());
  x.push_back(-std::numeric_limits<float>::infinity());
  std::vector<std::uint8_t> codes(x.size());
  book.encode(x.data(), x.size(), codes.data());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const float v = (x[i] - book.lo) * book.scale;  // the form before: branches per value
    const std::uint8_t before = v >= 254.5f ? std::uint8_t(255) : v > 0.0f ? std::uint8_t(v + 0.5f) : std::uint8_t(0);
    differ += codes[i] != before;
  }
  CHECK(differ == 0);
  CHECK(codes[codes.size() - 3] == 0);    // NaN
  CHECK(codes[codes.size() - 2] == 255);  // +inf
  CHECK(codes[codes.size() - 1] == 0);    // -inf
}

TEST_CASE("a database of format 4 still loads: its rows are copied, read in place or not, and its graph reads",
          "[io][database]") {
  const std::string file = std::string(C2F_SOURCE_DIR) + "/tests/fuzz/seeds/database/seed_stored_graph.c2f";
  const auto f = std::make_shared<const detail::MappedFile>(file);
  std::uint32_t version = 0;
  std::memcpy(&version, f->data() + 8, 4);
  REQUIRE(version == 4);  // written before format 5 (tests/fuzz/make_seed_stored_graph.cpp)
  const TrainedModels copied = load_trained_models(file);
  detail::RowsInPlace rows;
  const TrainedModels r = detail::parse_trained_models(f->data(), f->size(), file, &rows);
  REQUIRE(copied.objects.size() == 2);
  REQUIRE(copied.graphs.size() == 1);
  CHECK(copied.structures.ppf.empty());  // made on load
  CHECK(copied.structures.axes.empty());
  FeatureDatabaseBuilder a, b;
  copied.add_to(a);
  detail::add_rows_in_place(r, 0, rows, b);
  b.keep_rows_in_place(f);  // format 4's rows are not one block: copied all the same
  const auto da = a.build<BruteForceIndex>(), db = b.build<BruteForceIndex>();
  CHECK(da.descriptors() == db.descriptors());
  const char* at = reinterpret_cast<const char*>(db.descriptors().data());
  CHECK((at < f->data() || at >= f->data() + f->size()));
  const GraphIndex g = GraphIndex::load(copied.graph(0)->bytes, da.descriptors(), "seed");
  std::size_t idx = 0;
  float d = 0;
  REQUIRE(g.knn_search(da.descriptor(5), 1, &idx, &d) == 1);
  CHECK(idx == 5);
  // saved again, it is format 5, with the same rows
  const std::string saved = scratch_database("db_v4");
  save_trained_models(saved, copied);
  const TrainedModels again = load_trained_models(saved);
  FeatureDatabaseBuilder c;
  again.add_to(c);
  CHECK(c.build<BruteForceIndex>().descriptors() == da.descriptors());
}
