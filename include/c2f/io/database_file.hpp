#pragma once
/// @file
/// The trained-database file (`c2f train` writes it, `c2f recognize` reads it): every object's surfaces
/// (keypoints, normals, descriptors), its dense model, and the feature settings used, in a versioned,
/// checksummed binary file. A truncated or corrupted file is refused with a message saying which; a file
/// is written to a temporary name and renamed, so it is never left half-written. A graph index built at
/// training (GraphIndex, saved by HnswIndex) may be stored with the rows, one per descriptor type; any other
/// index is built again from the rows when the database is loaded.
///
/// Layout (little-endian): "C2FDB\r\n\x1a" | u32 version | u64 payload bytes | u64 checksum of the
/// payload | payload. The checksum is FNV-1a-64 over the bytes up to version 3; from version 4 it is FNV-1a-64
/// over 8-byte words in four lanes (detail::payload_checksum), which is not bound by one multiply per byte; from
/// version 5 it is that sum of each 4 MiB chunk, summed again (detail::chunked_checksum), so that the chunks can be
/// summed on several threads.
/// Payload: string metadata | u32 objects | per object: string name, u32 surfaces, per surface: u32 n, u32 dim, 3n
/// floats points, 3n floats normals, n*dim floats descriptors; then u32 n, 3n floats points, 3n floats normals of its
/// dense model. Version 2 adds, after the metadata, u32 extra descriptor types and their names (strings), and after
/// each object's dense model, per extra type: u32 surfaces and their records; every surface record starts with an i64
/// view number (-1: its position). Version 3 adds, after each object's dense model, u32 c (0 or n) and 3c
/// floats: the RGB of its points in [0, 1]. Version 4 adds, after the last object, u32 stored graphs and per
/// graph: u32 descriptor type (0: the primary one, t + 1: extra type t), u64 bytes, the bytes (GraphIndex).
/// Version 5 moves the descriptors out of the surface records (which keep u32 n, u32 dim) into one block per
/// descriptor type, after the last object and before the graphs: u32 blocks (1 + extra types), per block u32 type,
/// u32 dim, u64 rows, zero bytes up to the next file offset that is a multiple of 64, rows * dim floats: every
/// surface's rows of that type in the order the database builder merges them (TrainedModels::add_to /
/// add_extra_to). A loader can then keep a view of the mapped file as the merged rows instead of copying them
/// (SceneRecognizer). Then, still before the graphs, the PPF tables and revolution axes made at training
/// (detail::write_structures). Versions 1 to 4 still load (without colours before 3, without graphs before 4).

#include <Eigen/Core>
#if defined(__unix__) || defined(__APPLE__)
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#endif
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/pipeline/model_structures.hpp"
#include "c2f/search/any_index.hpp"
#include "c2f/search/feature_database.hpp"

namespace c2f {

/// One trained surface: keypoints with normals and their descriptors, in the object frame.
struct TrainedSurface {
  PointNormalCloud keypoints;    ///< 3 x n keypoints and normals [m]
  DescriptorMatrix descriptors;  ///< n x dim (0 x dim where detail::parse_trained_models left the rows in the file)
  /// the view it was computed from (surfaces of two descriptor types pair by it); -1: its position
  std::int64_t view = -1;
};

/// One trained object.
struct TrainedObject {
  std::string name;                      ///< the model's file name without extension
  std::vector<TrainedSurface> surfaces;  ///< one per view
  PointNormalCloud dense;                ///< dense model for ICP and verification
  Eigen::Matrix3Xf dense_colours;        ///< RGB in [0, 1] of each dense point, or empty (no colour)
  /// Surfaces of the extra descriptor types (TrainedModels::extra_types), one list per type; a view
  /// that gave no features of a type is left out of that list, so each surface names its view
  /// (TrainedSurface::view) to pair with the primary surfaces of the same view.
  std::vector<std::vector<TrainedSurface>> extra;
};

namespace detail {
/// Adds every object to a builder, in object order, and hands each of its surfaces of descriptor type `type`
/// (0: primary, t + 1: extra type t) to `add(object id, surface, object index, surface index)`; objects without
/// such surfaces are added empty, so that object ids agree across the types.
template <class Objects, class Add>
void add_objects_to(Objects& objects, FeatureDatabaseBuilder& b, std::size_t type, Add&& add) {
  for (std::size_t o = 0; o < objects.size(); ++o) {
    auto& obj = objects[o];
    const std::size_t id = b.add_object(obj.name);
    if (type > 0 && type - 1 >= obj.extra.size()) continue;
    auto& list = type == 0 ? obj.surfaces : obj.extra[type - 1];
    for (std::size_t i = 0; i < list.size(); ++i) add(id, list[i], o, i);
  }
}
/// The surface's view number for FeatureDatabaseBuilder::add_surface (invalid_index: its position).
inline std::size_t view_of(const TrainedSurface& s) { return s.view < 0 ? invalid_index : std::size_t(s.view); }
/// Calls `f(object, surface, object index, surface index)` for every surface of descriptor type `type` (0: primary,
/// t + 1: extra type t), in the order the database builder merges them.
template <class Objects, class F>
void for_each_surface(Objects& objects, std::size_t type, F&& f) {
  for (std::size_t o = 0; o < objects.size(); ++o) {
    auto& obj = objects[o];
    if (type > 0 && type - 1 >= obj.extra.size()) continue;
    auto& list = type == 0 ? obj.surfaces : obj.extra[type - 1];
    for (std::size_t i = 0; i < list.size(); ++i) f(obj, list[i], o, i);
  }
}
}  // namespace detail

/// A graph index over the merged rows of one descriptor type (HnswIndex::save(); loaded by GraphIndex::load()
/// over the rows that TrainedModels::add_to / add_extra_to give the database builder).
struct StoredGraph {
  std::size_t type = 0;             ///< 0: the primary descriptors, t + 1: extra type t
  std::vector<std::uint8_t> bytes;  ///< the graph (checked when it is loaded, not when the file is read)
};

/// Everything a database file holds.
struct TrainedModels {
  std::string metadata;  ///< feature settings (JSON text), so recognition matches training
  std::vector<TrainedObject> objects;
  std::vector<std::string> extra_types;  ///< names of the extra descriptor types (e.g. "sift"), in order
  std::vector<StoredGraph> graphs;       ///< at most one per descriptor type; empty: the index is built on load
  /// The dense models' PPF tables and revolution axes, made at training (workflow::train) so that a load need not
  /// make them (Recognizer's `made`); either part may be empty (made on load)
  ModelStructures structures;

  /// The stored graph of descriptor type `type` (0: primary, t + 1: extra type t), or nullptr.
  const StoredGraph* graph(std::size_t type) const {
    for (const auto& g : graphs)
      if (g.type == type) return &g;
    return nullptr;
  }

  /// Adds every surface to a builder, in object order.
  void add_to(FeatureDatabaseBuilder& builder) const {
    detail::add_objects_to(objects, builder, 0, [&](std::size_t id, const TrainedSurface& s, std::size_t, std::size_t) {
      builder.add_surface(id, s.keypoints, s.descriptors, detail::view_of(s));
    });
  }
  /// As add_to(), but moves every primary surface's descriptors into the builder (they are left empty here).
  void move_to(FeatureDatabaseBuilder& builder) {
    detail::add_objects_to(objects, builder, 0, [&](std::size_t id, TrainedSurface& s, std::size_t, std::size_t) {
      builder.add_surface(id, s.keypoints, std::move(s.descriptors), detail::view_of(s));
    });
  }
  /// Adds every object and its surfaces of extra type `t` to a builder, in object order (objects without
  /// such surfaces are added empty, so that object ids agree with add_to()).
  void add_extra_to(FeatureDatabaseBuilder& builder, std::size_t t) const {
    detail::add_objects_to(objects, builder, t + 1,
                           [&](std::size_t id, const TrainedSurface& s, std::size_t, std::size_t) {
                             builder.add_surface(id, s.keypoints, s.descriptors, detail::view_of(s));
                           });
  }
  /// The merged descriptors of descriptor type `type` (0: primary, t + 1: extra type t), in the order the database
  /// builder merges them (add_to / add_extra_to): the rows a StoredGraph of that type is over. They are handed to
  /// `use` (the view lives for the call only). Returns false, calling nothing, when the type has no surface.
  template <class Use>
  bool with_merged_rows(std::size_t type, Use&& use) const {
    FeatureDatabaseBuilder b;
    if (type == 0)
      add_to(b);
    else
      add_extra_to(b, type - 1);
    if (b.num_surfaces() == 0) return false;
    b.build([&](DescriptorView rows) {
      use(rows);
      return AnyIndex();  // nothing is searched: the database is dropped
    });
    return true;
  }
  /// Dense models by object id.
  std::vector<PointNormalCloud> dense_models() const {
    std::vector<PointNormalCloud> d;
    for (const auto& o : objects) d.push_back(o.dense);
    return d;
  }
};

namespace detail {
inline constexpr char db_magic[8] = {'C', '2', 'F', 'D', 'B', '\r', '\n', '\x1a'};
inline constexpr std::uint32_t db_version = 5;
inline constexpr std::size_t db_header_bytes = sizeof(db_magic) + 4 + 8 + 8;
inline constexpr std::size_t db_row_alignment = 64;  ///< version 5's row blocks start at file offsets so aligned

inline std::uint64_t fnv1a64(const char* p, std::size_t n) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= std::uint8_t(p[i]);
    h *= 0x100000001b3ull;
  }
  return h;
}

/// FNV-1a-64 over little-endian 8-byte words in four interleaved lanes (words 0, 4, 8, ... in lane 0), the bytes
/// after the last whole word into lane 0 one by one, then the lanes and the length folded in the same way. Each
/// step is a bijection of the lane, so a change of any one word always changes the sum.
inline std::uint64_t fnv1a64_lanes(const char* p, std::size_t n) {
  constexpr std::uint64_t basis = 0xcbf29ce484222325ull, prime = 0x100000001b3ull;
  std::uint64_t h[4] = {basis, basis ^ 1, basis ^ 2, basis ^ 3};
  const std::size_t words = n / 8;
  std::size_t i = 0;
  for (; i + 4 <= words; i += 4)
    for (std::size_t l = 0; l < 4; ++l) {
      std::uint64_t w;
      std::memcpy(&w, p + 8 * (i + l), 8);
      h[l] = (h[l] ^ w) * prime;
    }
  for (; i < words; ++i) {
    std::uint64_t w;
    std::memcpy(&w, p + 8 * i, 8);
    h[0] = (h[0] ^ w) * prime;
  }
  for (std::size_t b = words * 8; b < n; ++b) h[0] = (h[0] ^ std::uint8_t(p[b])) * prime;
  std::uint64_t r = basis;
  for (const std::uint64_t l : h) r = (r ^ l) * prime;
  return (r ^ std::uint64_t(n)) * prime;
}

/// Version 5's checksum: fnv1a64_lanes of each 4 MiB chunk of the payload (the last one shorter), then fnv1a64_lanes
/// over those sums (8 bytes each, in chunk order) with the payload's length folded in; the chunks on `threads`
/// threads (0: every core; the same sum on any number).
inline std::uint64_t chunked_checksum(const char* p, std::size_t n, std::size_t threads) {
  constexpr std::size_t chunk = std::size_t(1) << 22;
  std::vector<std::uint64_t> sums((n + chunk - 1) / chunk);
  parallel_for(sums.size(), threads,
               [&](std::size_t c) { sums[c] = fnv1a64_lanes(p + c * chunk, std::min(chunk, n - c * chunk)); });
  const std::uint64_t h =
      fnv1a64_lanes(reinterpret_cast<const char*>(sums.data()), sums.size() * sizeof(std::uint64_t));
  return (h ^ std::uint64_t(n)) * 0x100000001b3ull;
}

/// The payload checksum of a database file of format `version` (see the file comment), on `threads` threads from
/// version 5 on.
inline std::uint64_t payload_checksum(const char* p, std::size_t n, std::uint32_t version, std::size_t threads = 1) {
  return version >= 5 ? chunked_checksum(p, n, threads) : version >= 4 ? fnv1a64_lanes(p, n) : fnv1a64(p, n);
}

/// Flushes a written file to the disk (fsync), so that a rename after it never leaves a torn file.
inline bool sync_file(const std::string& file) {
#if defined(__unix__) || defined(__APPLE__)
  const int fd = ::open(file.c_str(), O_RDONLY);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0;
  ::close(fd);
  return ok;
#else
  (void)file;
  return true;
#endif
}

class Writer {
 public:
  template <class T>
  void pod(const T& v) {
    const char* p = reinterpret_cast<const char*>(&v);
    buf.insert(buf.end(), p, p + sizeof(T));
  }
  void str(const std::string& s) {
    pod(std::uint32_t(s.size()));
    buf.insert(buf.end(), s.begin(), s.end());
  }
  void floats(const float* p, std::size_t n) {
    if (n == 0) return;
    const char* c = reinterpret_cast<const char*>(p);
    buf.insert(buf.end(), c, c + n * sizeof(float));
  }
  /// Zero bytes up to the next file offset (the payload follows the header) that is a multiple of `alignment`.
  void align(std::size_t alignment) {
    while ((db_header_bytes + buf.size()) % alignment != 0) buf.push_back('\0');
  }
  std::vector<char> buf;
};

class Reader {
 public:
  /// `p` is the payload, which follows db_header_bytes of header in the file
  Reader(const char* p, std::size_t n, const std::string& path) : begin_(p), p_(p), end_(p + n), path_(path) {}
  template <class T>
  T pod() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, p_, sizeof(T));
    p_ += sizeof(T);
    return v;
  }
  std::string str() {
    const std::uint32_t n = pod<std::uint32_t>();
    need(n);
    std::string s(p_, n);
    p_ += n;
    return s;
  }
  void floats(float* out, std::size_t n) {
    if (n == 0) return;  // an empty matrix has no storage (memcpy from or to null is undefined)
    need(n * sizeof(float));
    std::memcpy(out, p_, n * sizeof(float));
    p_ += n * sizeof(float);
  }
  void bytes(char* out, std::size_t n) {
    if (n == 0) return;
    need(n);
    std::memcpy(out, p_, n);
    p_ += n;
  }
  /// Steps over n bytes; returns where they begin.
  const char* skip(std::size_t n) {
    need(n);
    const char* at = p_;
    p_ += n;
    return at;
  }
  /// Steps over the zero bytes that Writer::align() wrote.
  void align(std::size_t alignment) {
    while ((db_header_bytes + std::size_t(p_ - begin_)) % alignment != 0) {
      require(pod<char>() == '\0', "corrupt database '", path_, "': padding that is not zero");
    }
  }
  bool done() const { return p_ == end_; }
  void need(std::size_t n) const {
    require(std::size_t(end_ - p_) >= n, "corrupt database '", path_, "': a record runs past the end of the file");
  }
  /// Requires `count` records of `bytes_each` bytes (no product that could wrap around).
  void need_records(std::uint64_t count, std::uint64_t bytes_each) const {
    require(bytes_each == 0 || count <= std::uint64_t(end_ - p_) / bytes_each, "corrupt database '", path_,
            "': ", count, " records of ", bytes_each, " bytes run past the end of the file");
  }

 private:
  const char* begin_;
  const char* p_;
  const char* end_;
  std::string path_;
};

inline void write_cloud(Writer& w, const PointNormalCloud& c) {
  w.pod(std::uint32_t(c.points.cols()));
  w.floats(c.points.data(), std::size_t(c.points.size()));
  w.floats(c.normals.data(), std::size_t(c.normals.size()));
}
inline PointNormalCloud read_cloud(Reader& r, std::uint32_t n) {
  PointNormalCloud c;
  c.points.resize(3, Eigen::Index(n));
  c.normals.resize(3, Eigen::Index(n));
  r.floats(c.points.data(), 3 * std::size_t(n));
  r.floats(c.normals.data(), 3 * std::size_t(n));
  return c;
}
/// One object's surfaces of one descriptor type, without their rows (version 5: write_rows).
inline void write_surfaces(Writer& w, const TrainedObject& o, const std::vector<TrainedSurface>& surfaces) {
  w.pod(std::uint32_t(surfaces.size()));
  for (const auto& s : surfaces) {
    require(
        s.keypoints.points.cols() == s.descriptors.rows() && s.keypoints.normals.cols() == s.keypoints.points.cols(),
        "save_trained_models: a surface of '", o.name, "' has mismatched sizes");
    w.pod(std::int64_t(s.view));
    w.pod(std::uint32_t(s.keypoints.points.cols()));
    w.pod(std::uint32_t(s.descriptors.cols()));
    w.floats(s.keypoints.points.data(), std::size_t(s.keypoints.points.size()));
    w.floats(s.keypoints.normals.data(), std::size_t(s.keypoints.normals.size()));
  }
}

/// The row block of descriptor type `type`: every surface's rows of that type in the builder's merge order.
inline void write_rows(Writer& w, const std::vector<TrainedObject>& objects, std::size_t type) {
  std::uint64_t rows = 0;
  std::uint32_t dim = 0;
  for_each_surface(objects, type, [&](const TrainedObject& o, const TrainedSurface& s, std::size_t, std::size_t) {
    if (s.descriptors.rows() == 0) return;
    require(dim == 0 || std::size_t(s.descriptors.cols()) == dim, "save_trained_models: '", o.name,
            "' has descriptors of ", s.descriptors.cols(), " dimensions where others of its type have ", dim);
    require(all_finite(s.descriptors.data(), std::size_t(s.descriptors.size())),
            "save_trained_models: a descriptor of '", o.name, "' has a NaN or infinite value");
    dim = std::uint32_t(s.descriptors.cols());
    rows += std::uint64_t(s.descriptors.rows());
  });
  w.pod(std::uint32_t(type));
  w.pod(dim);
  w.pod(rows);
  w.align(db_row_alignment);
  for_each_surface(objects, type, [&](const TrainedObject&, const TrainedSurface& s, std::size_t, std::size_t) {
    w.floats(s.descriptors.data(), std::size_t(s.descriptors.size()));
  });
}

/// Version 5's model structures (ModelStructures): u32 tables (0 or objects), per table u8 made, and where made
/// f64 sampling_ratio, u32 angle_steps, f64 diameter, u32 n, 3n floats points, 3n floats normals, u64 pairs, zero
/// bytes up to a file offset that is a multiple of 8, per pair u64 key, u32 reference point, f32 alpha; then u32 axes
/// (0 or objects), where there are axes u32 turns, f32 tolerance, u64 max_points, and per axis 3 + 3 floats point and
/// direction, f64 min_overlap, u8 found.
inline void write_structures(Writer& w, const ModelStructures& s, std::size_t objects) {
  require(s.ppf.empty() || s.ppf.size() == objects, "save_trained_models: ", s.ppf.size(), " PPF tables for ", objects,
          " objects");
  require(s.axes.empty() || s.axes.size() == objects, "save_trained_models: ", s.axes.size(), " axes for ", objects,
          " objects");
  static_assert(sizeof(PpfModel::Entry) == 16, "a PPF pair is written as 16 bytes");
  w.pod(std::uint32_t(s.ppf.size()));
  for (const PpfModel& m : s.ppf) {
    w.pod(std::uint8_t(m.size() > 0));
    if (m.size() == 0) continue;
    w.pod(m.params().sampling_ratio);
    w.pod(std::uint32_t(m.params().angle_steps));
    w.pod(m.diameter());
    w.pod(std::uint32_t(m.size()));
    w.floats(m.sampled_points().data(), 3 * m.size());
    w.floats(m.sampled_normals().data(), 3 * m.size());
    w.pod(std::uint64_t(m.num_pairs()));
    w.align(alignof(PpfModel::Entry));  // a loader can read the pairs in place
    const char* e = reinterpret_cast<const char*>(m.entries());
    w.buf.insert(w.buf.end(), e, e + m.num_pairs() * sizeof(PpfModel::Entry));
  }
  w.pod(std::uint32_t(s.axes.size()));
  if (s.axes.empty()) return;
  w.pod(std::uint32_t(s.revolution.turns));
  w.pod(s.revolution.tolerance);
  w.pod(std::uint64_t(s.revolution.max_points));
  for (const RevolutionAxis& a : s.axes) {
    w.floats(a.point.data(), 3);
    w.floats(a.direction.data(), 3);
    w.pod(a.min_overlap);
    w.pod(std::uint8_t(a.found));
  }
}

}  // namespace detail

/// Writes a database file (to `path`.tmp, synced to the disk, then renamed onto `path`; the .tmp is removed
/// when any step fails).
/// @throws c2f::invalid_argument when there is nothing to write or sizes disagree;
///         std::runtime_error when the file cannot be written
inline void save_trained_models(const std::string& path, const TrainedModels& models) {
  detail::require(!models.objects.empty(), "save_trained_models: no object to save");
  detail::Writer w;
  w.str(models.metadata);
  w.pod(std::uint32_t(models.extra_types.size()));
  for (const auto& t : models.extra_types) w.str(t);
  w.pod(std::uint32_t(models.objects.size()));
  for (const auto& o : models.objects) {
    w.str(o.name);
    detail::write_surfaces(w, o, o.surfaces);
    detail::require(o.dense.normals.cols() == o.dense.points.cols(), "save_trained_models: the dense model of '",
                    o.name, "' needs one normal per point");
    detail::write_cloud(w, o.dense);
    detail::require(o.dense_colours.cols() == 0 || o.dense_colours.cols() == o.dense.points.cols(),
                    "save_trained_models: the dense model of '", o.name, "' has ", o.dense.points.cols(),
                    " points but ", o.dense_colours.cols(), " colours");
    w.pod(std::uint32_t(o.dense_colours.cols()));
    w.floats(o.dense_colours.data(), std::size_t(o.dense_colours.size()));
    detail::require(o.extra.size() <= models.extra_types.size(), "save_trained_models: '", o.name, "' has ",
                    o.extra.size(), " extra descriptor types but the models name ", models.extra_types.size());
    for (std::size_t t = 0; t < models.extra_types.size(); ++t)
      detail::write_surfaces(w, o, t < o.extra.size() ? o.extra[t] : std::vector<TrainedSurface>{});
  }
  w.pod(std::uint32_t(1 + models.extra_types.size()));
  for (std::size_t type = 0; type <= models.extra_types.size(); ++type) detail::write_rows(w, models.objects, type);
  detail::write_structures(w, models.structures, models.objects.size());
  w.pod(std::uint32_t(models.graphs.size()));
  for (std::size_t i = 0; i < models.graphs.size(); ++i) {
    const StoredGraph& g = models.graphs[i];
    detail::require(g.type <= models.extra_types.size() && models.graph(g.type) == &g,
                    "save_trained_models: a stored graph of descriptor type ", g.type, " (", models.extra_types.size(),
                    " extra types), or two of one type");
    w.pod(std::uint32_t(g.type));
    w.pod(std::uint64_t(g.bytes.size()));
    w.buf.insert(w.buf.end(), g.bytes.begin(), g.bytes.end());
  }
  const std::string tmp = path + ".tmp";
  auto fail = [&](const std::string& why) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw std::runtime_error(why);
  };
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw std::runtime_error("cannot write '" + tmp + "'");
    f.write(detail::db_magic, sizeof(detail::db_magic));
    const std::uint32_t version = detail::db_version;
    const std::uint64_t size = w.buf.size(), sum = detail::payload_checksum(w.buf.data(), w.buf.size(), version);
    f.write(reinterpret_cast<const char*>(&version), sizeof(version));
    f.write(reinterpret_cast<const char*>(&size), sizeof(size));
    f.write(reinterpret_cast<const char*>(&sum), sizeof(sum));
    f.write(w.buf.data(), std::streamsize(w.buf.size()));
    f.close();
    if (!f) fail("cannot write '" + tmp + "' (disk full?)");
  }
  if (!detail::sync_file(tmp)) fail("cannot sync '" + tmp + "' to disk");
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) fail("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
}

namespace detail {
/// A file's bytes, read-only: mapped where the system can (no copy through a buffer), else read. c2f replaces a
/// database by renaming a new file onto it, so a mapped file is never changed under the reader by c2f itself; a
/// file truncated or rewritten in place by another program (`cp` over it, `rsync --inplace`) while it is mapped
/// would end the process (SIGBUS) or change the rows under a database that keeps them in place: replace a
/// database that a process has loaded by renaming the new file onto it, as c2f does.
class MappedFile {
 public:
  explicit MappedFile(const std::string& path) {
    require(std::filesystem::is_regular_file(path), "cannot read database '", path, "': no such file");
#if defined(__unix__) || defined(__APPLE__)
    const int fd = ::open(path.c_str(), O_RDONLY);
    require(fd >= 0, "cannot read database '", path, "'");
    struct stat st {};
    const bool sized = ::fstat(fd, &st) == 0 && st.st_size > 0;
    void* map = sized ? ::mmap(nullptr, std::size_t(st.st_size), PROT_READ, MAP_PRIVATE, fd, 0) : MAP_FAILED;
    ::close(fd);
    if (map != MAP_FAILED) {
      map_ = map;
      size_ = std::size_t(st.st_size);
#ifdef MADV_SEQUENTIAL
      ::madvise(map_, size_, MADV_SEQUENTIAL);  // a hint: read ahead
#endif
      return;
    }
#endif
    std::ifstream f(path, std::ios::binary);
    require(bool(f), "cannot read database '", path, "'");
    copy_.resize(std::size_t(std::filesystem::file_size(path)));
    f.read(copy_.data(), std::streamsize(copy_.size()));
    require(bool(f) || copy_.empty(), "cannot read database '", path, "'");
    size_ = copy_.size();
  }
  ~MappedFile() {
#if defined(__unix__) || defined(__APPLE__)
    if (map_) ::munmap(map_, size_);
#endif
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  /// Takes back the read-ahead hint of the first pass (MADV_SEQUENTIAL, under which Linux may drop pages soon after
  /// they are read): for a mapping that a database keeps (its rows in place) and searches from then on.
  void advise_kept() const {
#if (defined(__unix__) || defined(__APPLE__)) && defined(MADV_NORMAL)
    if (map_) ::madvise(map_, size_, MADV_NORMAL);
#endif
  }
  const char* data() const { return map_ ? static_cast<const char*>(map_) : copy_.data(); }
  bool mapped() const { return map_ != nullptr; }  ///< false: the bytes were read into memory
  std::size_t size() const { return size_; }

 private:
  void* map_ = nullptr;
  std::size_t size_ = 0;
  std::vector<char> copy_;
};

/// Where each surface's descriptor rows begin in a database file's bytes, by descriptor type (0: primary,
/// t + 1: extra type t), object and surface (parse_trained_models with rows left in place).
/// Before format 5 the rows are floats at any alignment (the file's records are packed), read with memcpy; format 5's
/// row blocks lie at 64-byte file offsets, which FeatureDatabaseBuilder::keep_rows_in_place reads as floats in place
/// (it refuses a block that is not float-aligned and copies it instead).
using RowsInPlace = std::vector<std::vector<std::vector<const char*>>>;

inline TrainedModels parse_trained_models(const char* data, std::size_t bytes, const std::string& path,
                                          RowsInPlace* in_place, std::size_t threads = 1,
                                          const std::shared_ptr<const void>& owner = {});

/// Adds every object, and its surfaces of descriptor type `type` with their rows in place, to a builder in the
/// order of TrainedModels::add_to / add_extra_to; the rows must stay valid until the builder's build().
inline void add_rows_in_place(const TrainedModels& m, std::size_t type, const RowsInPlace& in_place,
                              FeatureDatabaseBuilder& b) {
  add_objects_to(m.objects, b, type, [&](std::size_t id, const TrainedSurface& s, std::size_t o, std::size_t i) {
    b.add_surface_rows(id, s.keypoints, in_place.at(type).at(o).at(i), std::size_t(s.keypoints.points.cols()),
                       std::size_t(s.descriptors.cols()), view_of(s));
  });
}
}  // namespace detail

/// Reads a database from the bytes of a database file; `path` names it in errors.
/// @throws c2f::invalid_argument as load_trained_models()
inline TrainedModels parse_trained_models(const char* data, std::size_t bytes, const std::string& path) {
  return detail::parse_trained_models(data, bytes, path, nullptr);
}

/// Reads a database file.
/// @throws c2f::invalid_argument when the file is missing, not a c2f database, of another version,
///         truncated, or corrupted (checksum), naming which
inline TrainedModels load_trained_models(const std::string& path) {
  const detail::MappedFile f(path);
  return parse_trained_models(f.data(), f.size(), path);
}

namespace detail {
/// The header of a database file's bytes checked (magic, version, size, checksum); returns the format version.
inline std::uint32_t check_database_header(std::string_view all, const std::string& path, std::size_t threads = 1) {
  const std::size_t header = db_header_bytes;
  require(all.size() >= sizeof(db_magic) && std::memcmp(all.data(), db_magic, sizeof(db_magic)) == 0, "'", path,
          "' is not a c2f database (wrong magic bytes)");
  require(all.size() >= header, "corrupt database '", path, "': truncated header");
  std::uint32_t version;
  std::uint64_t size, sum;
  std::memcpy(&version, all.data() + 8, 4);
  std::memcpy(&size, all.data() + 12, 8);
  std::memcpy(&sum, all.data() + 20, 8);
  require(version >= 1 && version <= db_version, "database '", path, "' has format version ", version,
          "; this c2f reads versions 1 to ", db_version, ": train it again");
  require(all.size() - header == size, "corrupt database '", path, "': truncated (", all.size() - header, " of ", size,
          " payload bytes)");
  require(payload_checksum(all.data() + header, size, version, threads) == sum, "corrupt database '", path,
          "': checksum mismatch");
  return version;
}

/// One object's surfaces of one descriptor type.
/// With `in_place`, the descriptors are left in the bytes (each surface's matrix 0 x dim) and where their rows
/// begin is appended to it.
inline std::vector<TrainedSurface> read_surfaces(Reader& r, std::uint32_t version, const std::string& path,
                                                 std::vector<const char*>* in_place = nullptr) {
  std::vector<TrainedSurface> out;
  const std::uint32_t surfaces = r.pod<std::uint32_t>();
  for (std::uint32_t s = 0; s < surfaces; ++s) {
    const std::int64_t view = version >= 2 ? r.pod<std::int64_t>() : -1;
    const std::uint32_t n = r.pod<std::uint32_t>(), dim = r.pod<std::uint32_t>();
    require(n == 0 || (dim >= 1 && dim <= (1u << 16)), "corrupt database '", path, "': a surface of ", dim,
            "-dimensional descriptors");
    r.need_records(n, (6 + (version >= 5 ? 0 : std::uint64_t(dim))) * sizeof(float));
    TrainedSurface ts;
    ts.view = view;
    ts.keypoints = read_cloud(r, n);
    if (version >= 5 || in_place) {  // from version 5 the rows follow in their type's block (read_row_blocks)
      ts.descriptors.resize(0, Eigen::Index(dim));
      if (in_place) in_place->push_back(version >= 5 ? nullptr : r.skip(std::size_t(n) * dim * sizeof(float)));
    } else {
      ts.descriptors.resize(Eigen::Index(n), Eigen::Index(dim));
      r.floats(ts.descriptors.data(), std::size_t(n) * dim);
    }
    out.push_back(std::move(ts));
  }
  return out;
}

/// One object: its name, primary surfaces, dense model (and its colours from version 3), extra types' surfaces.
inline TrainedObject read_object(Reader& r, std::uint32_t version, std::size_t extra_types, const std::string& path,
                                 RowsInPlace* in_place) {
  TrainedObject obj;
  obj.name = r.str();
  auto rows_of = [&](std::size_t type) {
    if (!in_place) return static_cast<std::vector<const char*>*>(nullptr);
    return &(*in_place)[type].emplace_back();
  };
  obj.surfaces = read_surfaces(r, version, path, rows_of(0));
  const std::uint32_t n = r.pod<std::uint32_t>();
  r.need_records(n, 6 * sizeof(float));
  obj.dense = read_cloud(r, n);
  if (version >= 3) {
    const std::uint32_t c = r.pod<std::uint32_t>();
    require(c == 0 || c == n, "corrupt database '", path, "': '", obj.name, "' has ", c, " colours for ", n,
            " dense points");
    r.need_records(c, 3 * sizeof(float));
    obj.dense_colours.resize(3, Eigen::Index(c));
    r.floats(obj.dense_colours.data(), 3 * std::size_t(c));
  }
  for (std::size_t t = 0; t < extra_types; ++t) obj.extra.push_back(read_surfaces(r, version, path, rows_of(t + 1)));
  return obj;
}

/// Version 5's row blocks: each surface's rows copied into its descriptors, or (`in_place`) where they begin set.
inline void read_row_blocks(Reader& r, TrainedModels& m, const std::string& path, RowsInPlace* in_place) {
  const std::uint32_t blocks = r.pod<std::uint32_t>();
  require(blocks == 1 + m.extra_types.size(), "corrupt database '", path, "': ", blocks, " row blocks for ",
          1 + m.extra_types.size(), " descriptor types");
  for (std::uint32_t type = 0; type < blocks; ++type) {
    require(r.pod<std::uint32_t>() == type, "corrupt database '", path, "': row block ", type, " of another type");
    const std::uint32_t dim = r.pod<std::uint32_t>();
    const std::uint64_t rows = r.pod<std::uint64_t>();
    r.align(db_row_alignment);
    std::uint64_t expected = 0;
    for_each_surface(m.objects, type, [&](const TrainedObject& o, const TrainedSurface& s, std::size_t, std::size_t) {
      const auto n = std::uint64_t(s.keypoints.points.cols());
      require(n == 0 || std::size_t(s.descriptors.cols()) == dim, "corrupt database '", path, "': a surface of '",
              o.name, "' has ", s.descriptors.cols(), "-dimensional descriptors in a block of ", dim);
      expected += n;
    });
    require(rows == expected, "corrupt database '", path, "': a row block of ", rows, " rows for ", expected,
            " keypoints");
    r.need_records(rows, std::uint64_t(dim) * sizeof(float));
    const char* block = r.skip(std::size_t(rows) * dim * sizeof(float));
    std::size_t at = 0;
    for_each_surface(m.objects, type, [&](TrainedObject&, TrainedSurface& s, std::size_t o, std::size_t i) {
      const std::size_t n = std::size_t(s.keypoints.points.cols()), bytes = n * dim * sizeof(float);
      if (in_place) {
        (*in_place).at(type).at(o).at(i) = block + at;
      } else {
        s.descriptors.resize(Eigen::Index(n), Eigen::Index(n == 0 ? s.descriptors.cols() : dim));
        if (bytes > 0) std::memcpy(s.descriptors.data(), block + at, bytes);
      }
      at += bytes;
    });
  }
}

/// One PPF table of version 5's model structures (write_structures), checked by PpfModel's constructor; its pairs
/// read where they lie when `owner` holds the bytes (and they are aligned), else copied.
inline PpfModel read_ppf_table(Reader& r, const std::string& path, const std::string& object,
                               const std::shared_ptr<const void>& owner) {
  PpfParams p;
  p.sampling_ratio = r.pod<double>();
  p.angle_steps = r.pod<std::uint32_t>();
  const double diameter = r.pod<double>();
  const std::uint32_t n = r.pod<std::uint32_t>();
  r.need_records(n, 6 * sizeof(float));
  const PointNormalCloud sampled = read_cloud(r, n);
  const std::uint64_t pairs = r.pod<std::uint64_t>();
  r.align(alignof(PpfModel::Entry));
  r.need_records(pairs, sizeof(PpfModel::Entry));
  const char* at = r.skip(std::size_t(pairs) * sizeof(PpfModel::Entry));
  try {
    if (owner && reinterpret_cast<std::uintptr_t>(at) % alignof(PpfModel::Entry) == 0)
      return PpfModel(p, diameter, sampled.points, sampled.normals, reinterpret_cast<const PpfModel::Entry*>(at),
                      std::size_t(pairs), owner);
    std::vector<PpfModel::Entry> entries(static_cast<std::size_t>(pairs));
    if (pairs > 0) std::memcpy(entries.data(), at, entries.size() * sizeof(PpfModel::Entry));
    return PpfModel(p, diameter, sampled.points, sampled.normals, std::move(entries));
  } catch (const invalid_argument& e) {
    throw_invalid("corrupt database '", path, "': the PPF table of '", object, "': ", e.what());
  }
}

/// Version 5's model structures (write_structures).
inline void read_structures(Reader& r, TrainedModels& m, const std::string& path,
                            const std::shared_ptr<const void>& owner) {
  const std::uint32_t tables = r.pod<std::uint32_t>();
  require(tables == 0 || tables == m.objects.size(), "corrupt database '", path, "': ", tables, " PPF tables for ",
          m.objects.size(), " objects");
  for (std::uint32_t o = 0; o < tables; ++o) {
    const std::uint8_t made = r.pod<std::uint8_t>();
    m.structures.ppf.push_back(made ? read_ppf_table(r, path, m.objects[o].name, owner) : PpfModel());
  }
  const std::uint32_t axes = r.pod<std::uint32_t>();
  require(axes == 0 || axes == m.objects.size(), "corrupt database '", path, "': ", axes, " revolution axes for ",
          m.objects.size(), " objects");
  if (axes == 0) return;
  m.structures.revolution.turns = r.pod<std::uint32_t>();
  m.structures.revolution.tolerance = r.pod<float>();
  m.structures.revolution.max_points = std::size_t(r.pod<std::uint64_t>());
  for (std::uint32_t o = 0; o < axes; ++o) {
    RevolutionAxis a;
    r.floats(a.point.data(), 3);
    r.floats(a.direction.data(), 3);
    a.min_overlap = r.pod<double>();
    a.found = r.pod<std::uint8_t>() != 0;
    require(a.point.allFinite() && a.direction.allFinite() && std::abs(a.direction.norm() - 1.0f) < 1e-3f &&
                std::isfinite(a.min_overlap),
            "corrupt database '", path, "': the revolution axis of '", m.objects[o].name, "'");
    m.structures.axes.push_back(a);
  }
}

/// Version 4's stored graphs, at most one per descriptor type (checked by GraphIndex::load when used).
inline void read_graphs(Reader& r, TrainedModels& m, const std::string& path) {
  const std::uint32_t graphs = r.pod<std::uint32_t>();
  require(graphs <= 1 + m.extra_types.size(), "corrupt database '", path, "': ", graphs, " stored graphs for ",
          1 + m.extra_types.size(), " descriptor types");
  for (std::uint32_t i = 0; i < graphs; ++i) {
    StoredGraph g;
    g.type = r.pod<std::uint32_t>();
    require(g.type <= m.extra_types.size() && !m.graph(g.type), "corrupt database '", path,
            "': a stored graph of descriptor type ", g.type, " (unknown, or twice)");
    const std::uint64_t n = r.pod<std::uint64_t>();
    r.need_records(n, 1);
    g.bytes.resize(std::size_t(n));
    r.bytes(reinterpret_cast<char*>(g.bytes.data()), g.bytes.size());
    m.graphs.push_back(std::move(g));
  }
}

/// parse_trained_models(); with `in_place`, every surface's descriptors are left in `data` (RowsInPlace). The
/// checksum is summed on `threads` threads (0: every core) where the format allows. With `owner`, which keeps `data`,
/// the stored PPF tables keep it and read their pairs where they lie.
inline TrainedModels parse_trained_models(const char* data, std::size_t bytes, const std::string& path,
                                          RowsInPlace* in_place, std::size_t threads,
                                          const std::shared_ptr<const void>& owner) {
  const std::string_view all(data, bytes);
  const std::uint32_t version = detail::check_database_header(all, path, threads);
  const std::size_t header = detail::db_header_bytes;
  detail::Reader r(all.data() + header, all.size() - header, path);
  TrainedModels m;
  m.metadata = r.str();
  if (version >= 2) {
    const std::uint32_t types = r.pod<std::uint32_t>();
    r.need_records(types, 4);
    for (std::uint32_t t = 0; t < types; ++t) m.extra_types.push_back(r.str());
  }
  if (in_place) in_place->assign(1 + m.extra_types.size(), {});
  const std::uint32_t objects = r.pod<std::uint32_t>();
  for (std::uint32_t o = 0; o < objects; ++o)
    m.objects.push_back(read_object(r, version, m.extra_types.size(), path, in_place));
  if (version >= 5) read_row_blocks(r, m, path, in_place);
  if (version >= 5) read_structures(r, m, path, owner);
  if (version >= 4) read_graphs(r, m, path);
  require(r.done(), "corrupt database '", path, "': trailing bytes after the last object");
  return m;
}
}  // namespace detail

}  // namespace c2f
