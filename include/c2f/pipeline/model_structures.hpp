#pragma once
/// @file
/// The structures the Recognizer derives from each object's dense model beside its KD tree: the point pair feature
/// table (PpfModel) and the axis of near rotational symmetry (RevolutionAxis). Making them takes seconds at some
/// dozens of objects, so a database can hold them made at training (TrainedModels::structures) and a Recognizer
/// takes them instead of making them again, where the parameters they depend on are its own.

#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/types.hpp"
#include "c2f/registration/ppf.hpp"
#include "c2f/registration/revolution.hpp"
#include "c2f/search/indexed_cloud.hpp"
#include "c2f/search/kdtree_index.hpp"

namespace c2f {

/// Every object's PPF table and revolution axis, by object id.
struct ModelStructures {
  /// The PPF tables (a default PpfModel where a model had no normals); empty: not made. Each model holds the
  /// PpfParams it was made with; only their sampling_ratio and angle_steps shape the table.
  std::vector<PpfModel> ppf;
  /// The axes, found with `revolution`'s turns, tolerance and max_points (its min_overlap only sets `found`);
  /// empty: not looked for.
  std::vector<RevolutionAxis> axes;
  RevolutionParams revolution;

  /// True when the tables can serve a recognizer with PPF parameters `p` over models of these diameters (a table for
  /// each model of a diameter > 0, none for the others): the same
  /// sampling_ratio and angle_steps, each table made for its model's diameter up to float rounding (a program built
  /// with other floating-point contraction computes the diameter a few ulps apart).
  bool ppf_fits(const PpfParams& p, const std::vector<double>& diameters) const {
    if (ppf.size() != diameters.size()) return false;
    for (std::size_t o = 0; o < ppf.size(); ++o) {
      const PpfModel& m = ppf[o];
      if (m.size() == 0) {
        if (diameters[o] > 0.0) return false;  // no table for a model that would have one: make them here
        continue;
      }
      if (!(std::abs(m.diameter() - diameters[o]) <= 1e-5 * diameters[o]) ||
          m.params().sampling_ratio != p.sampling_ratio || m.params().angle_steps != p.angle_steps)
        return false;
    }
    return true;
  }
  /// True when the axes were found as a recognizer with revolution parameters `p` over `objects` objects would.
  bool axes_fit(const RevolutionParams& p, std::size_t objects) const {
    return axes.size() == objects && p.turns == revolution.turns && p.tolerance == revolution.tolerance &&
           p.max_points == revolution.max_points;
  }
};

/// Each model's approximate_diameter(), 0 for a model without normals (no PPF table): what make_model_structures()
/// and ModelStructures::ppf_fits() take.
template <class Index>
std::vector<double> model_diameters(const std::vector<IndexedCloud<Index>>& models) {
  std::vector<double> d(models.size());
  for (std::size_t o = 0; o < models.size(); ++o)
    d[o] = models[o].has_normals() ? approximate_diameter(models[o].points()) : 0.0;
  return d;
}

/// Makes the PPF table (`make_ppf`) and the revolution axis (`revolution.turns > 0`) of each model, on
/// `num_threads` threads (0: every core; the same structures on any number).
/// @param models   each object's model (points with normals for either; a model without normals gets neither)
/// @param diameters model_diameters(models)
template <class Index>
ModelStructures make_model_structures(const std::vector<IndexedCloud<Index>>& models,
                                      const std::vector<double>& diameters, bool make_ppf, const PpfParams& ppf,
                                      const RevolutionParams& revolution, std::size_t num_threads) {
  ModelStructures s;
  s.revolution = revolution;
  if (make_ppf) {
    s.ppf.resize(models.size());
    detail::parallel_for(models.size(), num_threads, [&](std::size_t o) {
      if (models[o].has_normals() && diameters[o] > 0.0)
        s.ppf[o] = PpfModel(models[o].points(), models[o].normals(), diameters[o], ppf);
    });
  }
  if (revolution.turns > 0) {
    s.axes.resize(models.size());
    detail::parallel_for(models.size(), num_threads, [&](std::size_t o) {
      if (models[o].has_normals()) s.axes[o] = find_revolution_axis(models[o], revolution);
    });
  }
  return s;
}

}  // namespace c2f
