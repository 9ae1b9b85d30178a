#pragma once
/// @file
/// RANSAC (Fischler & Bolles 1981) over point correspondences with Umeyama as the minimal solver,
/// the "Umeyama inside RANSAC" step of the fine stage. Samples of 3 pairs are pre-rejected when
/// their triangle edges disagree (a rigid motion keeps lengths), as in Buch et al.'s prerejective
/// RANSAC. Hypotheses are drawn in fixed blocks from per-iteration random streams, so the result
/// depends on the seed and the input only, never on the thread count.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "c2f/core/detail/parallel.hpp"
#include "c2f/core/detail/random.hpp"
#include "c2f/core/error.hpp"
#include "c2f/registration/umeyama.hpp"

namespace c2f {

/// Parameters of ransac().
struct RansacParams {
  std::size_t max_iterations = 10000;  ///< hypotheses drawn at most
  double confidence = 0.999;           ///< stop once an all-inlier sample was drawn with this probability, in (0, 1)
  float inlier_threshold = 0.01f;      ///< a pair is an inlier when |T source - target| is below this [m]
  float edge_similarity = 0.9f;        ///< sampled edge lengths must agree to this ratio, in [0, 1) (0 = no check)
  std::size_t min_inliers = 3;         ///< fewer inliers than this is no consensus
  std::size_t refine_iterations = 2;   ///< refits on all inliers (Umeyama) after the search
  std::uint64_t seed = 42;             ///< random seed; the same seed gives the same pose for any thread count
  std::size_t num_threads = 0;         ///< threads (0 = all cores)
};

/// Result of ransac().
struct RansacResult {
  Eigen::Matrix4f T_target_source = Eigen::Matrix4f::Identity();  ///< best pose (identity without consensus)
  bool converged = false;            ///< a pose with at least min_inliers inliers was found
  std::size_t iterations = 0;        ///< hypotheses drawn
  std::size_t num_inliers = 0;       ///< inliers of the returned pose
  double inlier_ratio = 0.0;         ///< num_inliers / pairs
  double rmse = 0.0;                 ///< RMS residual of the inliers [m]
  std::vector<std::size_t> inliers;  ///< pair indices of the inliers, ascending
};

namespace detail {

inline void check_ransac_inputs(const Eigen::Matrix3Xf& source, const Eigen::Matrix3Xf& target,
                                const RansacParams& params) {
  const char* fn = "ransac: ";
  require(source.cols() == target.cols(), fn, "source has ", source.cols(), " points but target has ", target.cols());
  require(source.allFinite() && target.allFinite(), fn, "a point is NaN or infinite");
  require(params.confidence > 0.0 && params.confidence < 1.0, fn, "confidence must be in (0, 1), got ",
          params.confidence);
  require(params.inlier_threshold > 0.0f, fn, "inlier_threshold must be > 0 [m], got ", params.inlier_threshold);
  require(params.edge_similarity >= 0.0f && params.edge_similarity < 1.0f, fn,
          "edge_similarity must be in [0, 1), got ", params.edge_similarity);
  require(params.max_iterations > 0, fn, "max_iterations must be > 0");
}

/// The pairs RANSAC fits, and what it does with one pose or one sample.
class RansacPairs {
 public:
  struct Hypothesis {
    Eigen::Matrix4f T;
    std::size_t inliers = 0;
    double sse = std::numeric_limits<double>::infinity();  // truncated squared residuals
    bool valid = false;
  };

  RansacPairs(const Eigen::Matrix3Xf& source, const Eigen::Matrix3Xf& target, const RansacParams& params)
      : source_(source),
        target_(target),
        params_(params),
        n_(std::size_t(source.cols())),
        thr2_(params.inlier_threshold * params.inlier_threshold) {}

  std::size_t size() const { return n_; }
  /// |T source_i - target_i|^2
  float residual_sq(const Eigen::Matrix4f& T, std::size_t i) const {
    return (T.topLeftCorner<3, 3>() * source_.col(Eigen::Index(i)) + T.topRightCorner<3, 1>() -
            target_.col(Eigen::Index(i)))
        .squaredNorm();
  }
  /// Umeyama on the pairs listed.
  UmeyamaResult fit(const std::size_t* pairs, std::size_t m) const {
    return umeyama_pairs(
        m,
        [&](std::size_t i, Eigen::Vector3d& x, Eigen::Vector3d& y, double& w) {
          x = source_.col(Eigen::Index(pairs[i])).cast<double>();
          y = target_.col(Eigen::Index(pairs[i])).cast<double>();
          w = 1.0;
        },
        UmeyamaParams{});
  }
  /// The pairs within the inlier threshold of T, ascending.
  std::vector<std::size_t> inliers_of(const Eigen::Matrix4f& T) const {
    std::vector<std::size_t> in;
    for (std::size_t i = 0; i < n_; ++i)
      if (residual_sq(T, i) < thr2_) in.push_back(i);
    return in;
  }
  /// Hypothesis `iteration` of the seed's streams: a sample of 3 pairs, pre-rejected when its triangle's edges
  /// disagree, fitted and scored; left invalid when rejected or degenerate.
  void draw(std::size_t iteration, Hypothesis& h) const {
    SplitMix64 rng(params_.seed, iteration);
    std::size_t s[3];
    s[0] = rng.below(n_);
    do s[1] = rng.below(n_);
    while (s[1] == s[0]);
    do s[2] = rng.below(n_);
    while (s[2] == s[0] || s[2] == s[1]);
    if (params_.edge_similarity > 0.0f) {
      for (int a = 0; a < 3; ++a) {
        const int b = (a + 1) % 3;
        const float ls = (source_.col(Eigen::Index(s[a])) - source_.col(Eigen::Index(s[b]))).norm();
        const float lt = (target_.col(Eigen::Index(s[a])) - target_.col(Eigen::Index(s[b]))).norm();
        const float lo = std::min(ls, lt), hi = std::max(ls, lt);
        if (!(hi > 0.0f) || lo < params_.edge_similarity * hi) return;
      }
    }
    const UmeyamaResult u = fit(s, 3);
    if (!u.valid) return;
    h.T = u.T_target_source;
    h.valid = true;
    score(h);
  }
  /// Strict: earlier iterations win ties.
  static bool better(const Hypothesis& a, const Hypothesis& b) {
    if (!a.valid) return false;
    if (!b.valid) return true;
    if (a.inliers != b.inliers) return a.inliers > b.inliers;
    return a.sse < b.sse;
  }

 private:
  void score(Hypothesis& h) const {
    std::size_t count = 0;
    double sse = 0.0;
    for (std::size_t i = 0; i < n_; ++i) {
      const float e = residual_sq(h.T, i);
      if (e < thr2_) {
        ++count;
        sse += e;
      } else {
        sse += thr2_;
      }
    }
    h.inliers = count;
    h.sse = sse;
  }
  const Eigen::Matrix3Xf& source_;
  const Eigen::Matrix3Xf& target_;
  const RansacParams& params_;
  std::size_t n_;
  float thr2_;
};

/// The best hypothesis, drawn in blocks of 256 (in parallel, in chunks of 32) until the confidence is reached or
/// max_iterations were drawn; `drawn` gets how many were.
inline RansacPairs::Hypothesis ransac_search(const RansacPairs& pairs, const RansacParams& params, std::size_t& drawn) {
  constexpr std::size_t block = 256, chunk = 32;
  const std::size_t n = pairs.size();
  std::vector<RansacPairs::Hypothesis> hyps(block);
  RansacPairs::Hypothesis best;
  std::size_t done = 0, needed = params.max_iterations;
  const double log_fail = std::log(1.0 - params.confidence);
  while (done < needed) {
    const std::size_t count = std::min(block, needed - done);
    for (auto& h : hyps) h = RansacPairs::Hypothesis{};
    parallel_for((count + chunk - 1) / chunk, params.num_threads, [&](std::size_t c) {
      for (std::size_t j = c * chunk; j < std::min(count, (c + 1) * chunk); ++j) pairs.draw(done + j, hyps[j]);
    });
    for (std::size_t j = 0; j < count; ++j)
      if (RansacPairs::better(hyps[j], best)) best = hyps[j];
    done += count;
    if (best.valid && best.inliers >= 3) {
      const double w = double(best.inliers) / double(n);
      const double p_good = w * w * w;
      if (p_good >= 1.0) {
        needed = done;
      } else {
        const double k = log_fail / std::log(1.0 - p_good);
        if (std::isfinite(k)) needed = std::min(params.max_iterations, std::max(done, std::size_t(std::ceil(k))));
      }
    }
  }
  drawn = done;
  return best;
}

}  // namespace detail

/// Robust rigid transform from pairs (source.col(i), target.col(i)) with outliers among them.
/// Fewer than 3 pairs, or only degenerate samples, give `converged == false`.
/// @throws c2f::invalid_argument on different sizes, NaN/inf points, or parameters out of range
[[nodiscard]] inline RansacResult ransac(const Eigen::Matrix3Xf& source, const Eigen::Matrix3Xf& target,
                                         const RansacParams& params = {}) {
  detail::check_ransac_inputs(source, target, params);
  RansacResult result;
  const std::size_t n = std::size_t(source.cols());
  if (n < 3) return result;
  const detail::RansacPairs pairs(source, target, params);
  const detail::RansacPairs::Hypothesis best = detail::ransac_search(pairs, params, result.iterations);
  const std::size_t min_inliers = std::max<std::size_t>(3, params.min_inliers);
  if (!best.valid || best.inliers < min_inliers) return result;
  // refits on all inliers, kept only while they do not lose consensus
  Eigen::Matrix4f T = best.T;
  std::vector<std::size_t> in = pairs.inliers_of(T);
  for (std::size_t r = 0; r < params.refine_iterations && in.size() >= 3; ++r) {
    const UmeyamaResult u = pairs.fit(in.data(), in.size());
    if (!u.valid) break;
    std::vector<std::size_t> in2 = pairs.inliers_of(u.T_target_source);
    if (in2.size() < in.size()) break;
    T = u.T_target_source;
    in.swap(in2);
  }
  if (in.size() < min_inliers) return result;
  double sq = 0.0;
  for (std::size_t i : in) sq += pairs.residual_sq(T, i);
  result.T_target_source = T;
  result.converged = true;
  result.num_inliers = in.size();
  result.inlier_ratio = double(in.size()) / double(n);
  result.rmse = std::sqrt(sq / double(in.size()));
  result.inliers = std::move(in);
  return result;
}

}  // namespace c2f
