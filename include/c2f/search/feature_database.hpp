#pragma once
/// @file
/// The feature database of Section 3.1: every trained surface's entries
/// f = [object, surface, xyz, normal, descriptor] in one store, with ONE index over all descriptors.
/// Built once by FeatureDatabaseBuilder, then queried concurrently through const member functions.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "c2f/core/descriptors.hpp"
#include "c2f/core/detail/huge_pages.hpp"
#include "c2f/core/error.hpp"
#include "c2f/core/traits.hpp"
#include "c2f/core/types.hpp"
#include "c2f/search/index_traits.hpp"

namespace c2f {

/// One trained surface (a view of an object): its object and its rows in the database.
struct SurfaceInfo {
  std::size_t object = 0;  ///< object id
  std::size_t view = 0;    ///< view number within the object: as given to add_surface, else the order added
  std::size_t first = 0;   ///< first database row of this surface
  std::size_t count = 0;   ///< number of rows (descriptors) of this surface
};

/// The merged feature store. Rows are grouped by object, then by surface, so every object and every
/// surface is a contiguous row range. Move-only: the index holds views of the stored descriptors.
template <class Index>
class FeatureDatabase {
 public:
  C2F_STATIC_ASSERT_INDEX(Index);
  using index_type = Index;

  FeatureDatabase() = default;
  FeatureDatabase(FeatureDatabase&&) noexcept = default;
  FeatureDatabase& operator=(FeatureDatabase&&) noexcept = default;
  FeatureDatabase(const FeatureDatabase&) = delete;
  FeatureDatabase& operator=(const FeatureDatabase&) = delete;

  std::size_t size() const { return entry_surface_.size(); }  ///< number of entries (rows)
  std::size_t dim() const { return dim_; }
  std::size_t num_objects() const { return object_names_.size(); }
  std::size_t num_surfaces() const { return surfaces_.size(); }
  bool has_normals() const { return has_normals_; }

  const std::string& object_name(std::size_t object) const { return object_names_.at(object); }
  /// Object id of a name, or invalid_index.
  std::size_t find_object(const std::string& name) const {
    for (std::size_t o = 0; o < object_names_.size(); ++o)
      if (object_names_[o] == name) return o;
    return invalid_index;
  }
  const SurfaceInfo& surface(std::size_t s) const { return surfaces_.at(s); }
  /// Global surface ids of an object: [first, first + count).
  std::pair<std::size_t, std::size_t> object_surfaces(std::size_t object) const { return object_surfaces_.at(object); }
  /// Row range [first, first + count) of an object.
  std::pair<std::size_t, std::size_t> object_rows(std::size_t object) const {
    const auto [s0, ns] = object_surfaces(object);
    if (ns == 0) return {0, 0};
    const SurfaceInfo& a = surfaces_[s0];
    const SurfaceInfo& b = surfaces_[s0 + ns - 1];
    return {a.first, b.first + b.count - a.first};
  }

  std::size_t surface_of(std::size_t row) const { return entry_surface_[row]; }
  std::size_t object_of(std::size_t row) const { return surfaces_[entry_surface_[row]].object; }
  Eigen::Vector3f point(std::size_t row) const { return points_.col(Eigen::Index(row)); }
  Eigen::Vector3f normal(std::size_t row) const { return normals_.col(Eigen::Index(row)); }
  const float* descriptor(std::size_t row) const { return rows_ + row * dim_; }

  const Eigen::Matrix3Xf& points() const { return points_; }
  const Eigen::Matrix3Xf& normals() const { return normals_; }
  /// Every row, size() x dim(): the database's own, or a view of the rows the builder was told to keep in place
  /// (FeatureDatabaseBuilder::keep_rows_in_place).
  DescriptorView descriptors() const { return {rows_, Eigen::Index(size()), Eigen::Index(dim_)}; }
  /// The one index over every descriptor; row ids are database rows.
  const Index& index() const { return index_; }

 private:
  friend class FeatureDatabaseBuilder;
  std::vector<std::string> object_names_;
  std::vector<SurfaceInfo> surfaces_;
  std::vector<std::pair<std::size_t, std::size_t>> object_surfaces_;
  std::vector<std::uint32_t> entry_surface_;
  Eigen::Matrix3Xf points_, normals_;
  DescriptorMatrix descriptors_;            // the rows, unless they are kept in place
  std::shared_ptr<const void> rows_owner_;  // what holds the rows kept in place (e.g. a mapped file)
  const float* rows_ = nullptr;             // descriptors_.data(), or the rows in place
  std::size_t dim_ = 0;
  bool has_normals_ = false;
  Index index_;
};

/// Collects objects and their surfaces, checks them, and builds a FeatureDatabase.
class FeatureDatabaseBuilder {
 public:
  /// Adds an object and returns its id.
  /// @throws c2f::invalid_argument when the name is empty or already used
  std::size_t add_object(const std::string& name) {
    detail::require(!name.empty(), "FeatureDatabaseBuilder::add_object: name is empty");
    for (const auto& o : objects_)
      detail::require(o.name != name, "FeatureDatabaseBuilder::add_object: object '", name, "' was already added");
    objects_.push_back({name, {}});
    return objects_.size() - 1;
  }

  /// Adds one surface (view) of an object: keypoints (with normals when the cloud type has them)
  /// and one descriptor per keypoint. Returns the surface's view number within the object.
  /// @param object      id from add_object
  /// @param keypoints   N keypoints [m] in the object frame (any cloud type with cloud_traits)
  /// @param descriptors N descriptors (any type with feature_traits), all of one dimension; a DescriptorMatrix
  ///                    passed as an rvalue is moved in, not copied
  /// @throws c2f::invalid_argument on an unknown object, N == 0, N mismatch, a dimension that differs
  ///         from earlier surfaces, NaN/inf values, zero normals, or normals on some surfaces only
  /// @param view        the view's number (SurfaceInfo::view), e.g. to pair surfaces of two descriptor
  ///                    types of the same view; invalid_index: the object's surface count so far
  template <class Cloud, class Features>
  std::size_t add_surface(std::size_t object, const Cloud& keypoints, Features&& descriptors,
                          std::size_t view = invalid_index) {
    static_assert(traits::is_features_v<std::decay_t<Features>>, "c2f: descriptors need c2f::traits::feature_traits");
    Surface s = checked_surface("FeatureDatabaseBuilder::add_surface: ", object, keypoints,
                                traits::num_features(descriptors), traits::feature_dim(descriptors), view);
    if constexpr (std::is_same_v<Features, DescriptorMatrix>) {  // an rvalue (an lvalue deduces a reference)
      for (std::size_t i = 0; i < s.rows; ++i)
        detail::require(detail::all_finite(descriptors.row(Eigen::Index(i)).data(), s.dim),
                        "FeatureDatabaseBuilder::add_surface: descriptor ", i, " has a NaN or infinite value");
      s.descriptors = std::move(descriptors);
    } else {
      s.descriptors = copy_descriptors(descriptors, "FeatureDatabaseBuilder::add_surface");
    }
    return push(object, std::move(s));
  }

  /// As add_surface(), but the n x dim row-major floats at `rows` (any alignment, as in a file's bytes) are not
  /// copied here: build() reads them, once, into the database's merged rows (and only then refuses NaN/inf
  /// values). For rows that already lie in memory, such as a mapped database file: they must stay valid and
  /// unchanged until build() returns.
  template <class Cloud>
  std::size_t add_surface_rows(std::size_t object, const Cloud& keypoints, const void* rows, std::size_t n,
                               std::size_t dim, std::size_t view = invalid_index) {
    detail::require(rows != nullptr, "FeatureDatabaseBuilder::add_surface_rows: no rows");
    Surface s = checked_surface("FeatureDatabaseBuilder::add_surface_rows: ", object, keypoints, n, dim, view);
    s.borrowed = rows;
    return push(object, std::move(s));
  }

  std::size_t num_objects() const { return objects_.size(); }
  std::size_t num_surfaces() const { return num_surfaces_; }

  /// The rows given to add_surface_rows() belong to `owner` (e.g. a mapped database file of format 5, whose rows of
  /// each descriptor type are one block in merge order). When every surface was added so and each one's rows follow
  /// the previous one's in memory, at float alignment, build() keeps `owner` and a view of the rows in the
  /// database instead of copying them; otherwise it copies them as without this call.
  void keep_rows_in_place(std::shared_ptr<const void> owner) { rows_owner_ = std::move(owner); }

  /// Builds the database; `make_index(DescriptorView all_rows)` returns the index (it may keep the
  /// view: the database keeps the rows alive and in place). The builder is left empty, also when it throws.
  /// @throws c2f::invalid_argument when there is no surface, or (add_surface_rows) a NaN/inf value
  template <class MakeIndex>
  auto build(MakeIndex&& make_index) {
    using Index = std::decay_t<decltype(make_index(std::declval<DescriptorView>()))>;
    detail::require(num_surfaces_ > 0, "FeatureDatabaseBuilder::build: no surface was added");
    FeatureDatabase<Index> db;
    try {
      merge_into(db);
    } catch (...) {
      *this = FeatureDatabaseBuilder{};  // some surfaces' rows are already freed: left empty, not half built
      throw;
    }
    *this = FeatureDatabaseBuilder{};
    db.index_ = make_index(db.descriptors());
    return db;
  }

  /// Builds the database with `Index(view, params)`.
  template <class Index>
  FeatureDatabase<Index> build(const typename Index::Params& params) {
    return build([&](DescriptorView v) { return Index(v, params); });
  }

  /// Builds the database with `Index(view)`.
  template <class Index>
  FeatureDatabase<Index> build() {
    return build([](DescriptorView v) { return Index(v); });
  }

 private:
  struct Surface {
    Eigen::Matrix3Xf points, normals;
    DescriptorMatrix descriptors;
    const void* borrowed = nullptr;  // add_surface_rows: the caller's rows, read by build()
    std::size_t rows = 0, dim = 0, view = 0;
    bool with_normals = false;
  };
  struct Object {
    std::string name;
    std::vector<Surface> surfaces;
  };

  /// The surface's keypoints and normals checked and copied; its descriptors' count and dimension checked
  /// (the builder's dimension and normals are set by push(), once the surface is accepted).
  template <class Cloud>
  Surface checked_surface(const char* fn, std::size_t object, const Cloud& keypoints, std::size_t nd, std::size_t d,
                          std::size_t view) {
    static_assert(traits::is_cloud_v<Cloud>, "c2f: keypoints need c2f::traits::cloud_traits");
    detail::require(object < objects_.size(), fn, "unknown object id ", object);
    const std::size_t n = traits::size(keypoints);
    detail::require(n > 0, fn, "surface of '", objects_[object].name, "' has no keypoints");
    detail::require(n == nd, fn, "keypoints has ", n, " points but descriptors has ", nd, " rows");
    detail::require(d > 0, fn, "descriptors have dimension 0");
    detail::require(dim_ == 0 || d == dim_, fn, "descriptors have dimension ", d, " but earlier surfaces have ", dim_);
    constexpr bool with_normals = traits::has_normals_v<Cloud>;
    detail::require(num_surfaces_ == 0 || with_normals == has_normals_, fn,
                    "every surface must come with normals, or none");
    Surface s;
    s.rows = n;
    s.dim = d;
    s.with_normals = with_normals;
    s.view = view == invalid_index ? objects_[object].surfaces.size() : view;
    s.points.resize(3, Eigen::Index(n));
    s.normals.setZero(3, Eigen::Index(n));
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(keypoints, i);
      detail::require(p.allFinite(), fn, "keypoint ", i, " is NaN or infinite");
      s.points.col(Eigen::Index(i)) = p;
      if constexpr (with_normals) {
        const Eigen::Vector3f nrm = traits::normal(keypoints, i);
        const float len = nrm.norm();
        detail::require(std::isfinite(len) && len > 1e-6f, fn, "normal ", i, " is zero, NaN or infinite");
        s.normals.col(Eigen::Index(i)) = nrm / len;
      }
    }
    return s;
  }

  std::size_t push(std::size_t object, Surface s) {
    dim_ = s.dim;
    has_normals_ = s.with_normals;
    ++num_surfaces_;
    objects_[object].surfaces.push_back(std::move(s));
    return objects_[object].surfaces.size() - 1;
  }

  /// The first surface's rows when every surface's rows are in place (add_surface_rows), one block in merge order at
  /// float alignment, and their owner is known (keep_rows_in_place); else nullptr.
  const float* rows_block() const {
    if (!rows_owner_) return nullptr;
    const char* next = nullptr;
    const void* first = nullptr;
    for (const auto& o : objects_)
      for (const auto& s : o.surfaces) {
        const char* at = static_cast<const char*>(s.borrowed);
        if (!at || (next && at != next)) return nullptr;
        if (!first) first = at;
        next = at + s.rows * dim_ * sizeof(float);
      }
    if (reinterpret_cast<std::uintptr_t>(first) % alignof(float) != 0) return nullptr;
    return static_cast<const float*>(first);
  }

  /// Every surface's rows into the database's merged arrays, in object then surface order (the descriptors a view
  /// of the rows in place where rows_block() finds them one block).
  template <class Index>
  void merge_into(FeatureDatabase<Index>& db) {
    std::size_t rows = 0;
    for (const auto& o : objects_)
      for (const auto& s : o.surfaces) rows += s.rows;
    db.points_.resize(3, Eigen::Index(rows));
    db.normals_.resize(3, Eigen::Index(rows));
    db.dim_ = dim_;
    const float* block = rows_block();
    if (block) {
      db.rows_ = block;
      db.rows_owner_ = rows_owner_;
    } else {
      db.descriptors_.resize(Eigen::Index(rows), Eigen::Index(dim_));
      detail::advise_huge_pages(db.descriptors_.data(), rows * dim_ * sizeof(float));  // before its first write
      db.rows_ = db.descriptors_.data();
    }
    db.entry_surface_.resize(rows);
    db.has_normals_ = has_normals_;
    std::size_t r = 0;
    for (std::size_t o = 0; o < objects_.size(); ++o) {
      db.object_names_.push_back(objects_[o].name);
      db.object_surfaces_.emplace_back(db.surfaces_.size(), objects_[o].surfaces.size());
      for (Surface& s : objects_[o].surfaces) {
        const auto n = Eigen::Index(s.rows);
        db.points_.middleCols(Eigen::Index(r), n) = s.points;
        db.normals_.middleCols(Eigen::Index(r), n) = s.normals;
        if (s.borrowed) {
          const float* out = db.rows_ + r * dim_;
          if (!block)
            std::memcpy(db.descriptors_.row(Eigen::Index(r)).data(), s.borrowed, s.rows * dim_ * sizeof(float));
          for (std::size_t i = 0; i < s.rows; ++i)
            detail::require(detail::all_finite(out + i * dim_, dim_), "FeatureDatabaseBuilder::build: descriptor ", i,
                            " of a surface of '", objects_[o].name, "' has a NaN or infinite value");
        } else {
          db.descriptors_.middleRows(Eigen::Index(r), n) = s.descriptors;
          s.descriptors = DescriptorMatrix();  // freed as it is copied
        }
        std::fill_n(db.entry_surface_.begin() + std::ptrdiff_t(r), n, std::uint32_t(db.surfaces_.size()));
        db.surfaces_.push_back({o, s.view, r, s.rows});
        r += s.rows;
      }
    }
  }

  std::vector<Object> objects_;
  std::size_t dim_ = 0, num_surfaces_ = 0;
  bool has_normals_ = false;
  std::shared_ptr<const void> rows_owner_;  // keep_rows_in_place
};

}  // namespace c2f
