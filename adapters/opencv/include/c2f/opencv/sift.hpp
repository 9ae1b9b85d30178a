#pragma once
/// @file
/// SIFT (cv::SIFT, Lowe 2004) on the colour image, each keypoint back-projected to 3D through the
/// registered depth, with the 3D normal there: the 2D half of the generalized feature vector
/// f = [surface, xyz, normal, descriptor]. Keypoints without valid depth, or where no normal can be
/// fitted, are dropped and counted.

#include <Eigen/Core>
#include <cstddef>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "c2f/core/error.hpp"
#include "c2f/core/types.hpp"
#include "c2f/opencv/rgbd.hpp"

namespace c2f::opencv {

/// Parameters of sift_features().
struct SiftParams {
  int max_features = 0;              ///< keep the strongest this many (0 = all), cv::SIFT nfeatures
  int octave_layers = 3;             ///< cv::SIFT nOctaveLayers
  double contrast_threshold = 0.04;  ///< cv::SIFT contrastThreshold (lower: more keypoints in weak texture)
  double edge_threshold = 10.0;      ///< cv::SIFT edgeThreshold
  double sigma = 1.6;                ///< cv::SIFT sigma
  /// RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, then square-root, so that Euclidean
  /// distance compares like the Hellinger kernel. Off: the descriptor is only L2-normalised. Either
  /// way descriptors have unit length, like SHOT, so squared-distance thresholds are in [0, 4].
  bool root_sift = false;
  int normal_radius_px = 3;           ///< window of the normal fit [pixels]
  float normal_max_distance = 0.02f;  ///< points farther from the keypoint are left out of the fit [m]
};

/// SIFT features of one image with their 3-D positions.
struct SiftFeatures {
  std::vector<cv::KeyPoint> keypoints2d;  ///< the kept keypoints, row i of descriptors
  Eigen::Matrix3Xf points;                ///< 3 x K positions, camera frame [m]
  Eigen::Matrix3Xf normals;               ///< 3 x K unit normals, towards the camera
  DescriptorMatrix descriptors;           ///< K x 128, unit length
  std::size_t detected = 0;               ///< keypoints SIFT found
  std::size_t dropped_no_depth = 0;       ///< of those, without valid depth at their pixel
  std::size_t dropped_no_normal = 0;      ///< of those, with too few valid neighbours for a normal
  std::size_t size() const { return keypoints2d.size(); }
};

/// SIFT on `color` (CV_8UC3 BGR or CV_8UC1), back-projected through the organized point image `xyz`
/// (CV_32FC3 of the same size, NaN = no depth, as frame_points() gives it).
/// @param mask optional CV_8UC1 of the same size: keypoints only where it is non-zero
/// @throws c2f::invalid_argument on empty images, wrong types or sizes that differ
inline SiftFeatures sift_features(const cv::Mat& color, const cv::Mat& xyz, const SiftParams& params = {},
                                  const cv::Mat& mask = cv::Mat()) {
  const char* fn = "sift_features: ";
  ::c2f::detail::require(!color.empty(), fn, "the colour image is empty");
  ::c2f::detail::require(color.type() == CV_8UC3 || color.type() == CV_8UC1, fn,
                         "the colour image must be CV_8UC3 or CV_8UC1");
  ::c2f::detail::require(xyz.type() == CV_32FC3 && xyz.size() == color.size(), fn,
                         "the point image must be CV_32FC3 of the colour image's size");
  ::c2f::detail::require(mask.empty() || (mask.type() == CV_8UC1 && mask.size() == color.size()), fn,
                         "the mask must be CV_8UC1 of the colour image's size");
  ::c2f::detail::require(params.max_features >= 0 && params.octave_layers > 0 && params.contrast_threshold >= 0 &&
                             params.edge_threshold > 0 && params.sigma > 0 && params.normal_radius_px > 0 &&
                             params.normal_max_distance > 0,
                         fn, "parameters out of range");
  cv::Mat gray;
  if (color.channels() == 3)
    cv::cvtColor(color, gray, cv::COLOR_BGR2GRAY);
  else
    gray = color;
  auto sift = cv::SIFT::create(params.max_features, params.octave_layers, params.contrast_threshold,
                               params.edge_threshold, params.sigma);
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  sift->detectAndCompute(gray, mask, kps, desc);
  SiftFeatures out;
  out.detected = kps.size();
  std::vector<Eigen::Vector3f> pts, nrm;
  std::vector<int> rows;
  for (std::size_t i = 0; i < kps.size(); ++i) {
    const int u = cvRound(kps[i].pt.x), v = cvRound(kps[i].pt.y);
    if (u < 0 || v < 0 || u >= xyz.cols || v >= xyz.rows || !valid_point(xyz.at<cv::Vec3f>(v, u))) {
      ++out.dropped_no_depth;
      continue;
    }
    const Eigen::Vector3f n = organized_normal(xyz, u, v, params.normal_radius_px, params.normal_max_distance);
    if (!n.allFinite()) {
      ++out.dropped_no_normal;
      continue;
    }
    const cv::Vec3f& p = xyz.at<cv::Vec3f>(v, u);
    pts.emplace_back(p[0], p[1], p[2]);
    nrm.push_back(n);
    rows.push_back(int(i));
    out.keypoints2d.push_back(kps[i]);
  }
  const Eigen::Index k = Eigen::Index(rows.size());
  out.points.resize(3, k);
  out.normals.resize(3, k);
  out.descriptors.resize(k, 128);
  for (Eigen::Index j = 0; j < k; ++j) {
    out.points.col(j) = pts[std::size_t(j)];
    out.normals.col(j) = nrm[std::size_t(j)];
    const float* d = desc.ptr<float>(rows[std::size_t(j)]);
    Eigen::Map<const Eigen::RowVectorXf> row(d, 128);
    Eigen::RowVectorXf r = row;
    if (params.root_sift) {
      const float l1 = r.cwiseAbs().sum();
      r = l1 > 0 ? Eigen::RowVectorXf((r.cwiseAbs() / l1).cwiseSqrt()) : r;
    }
    const float l2 = r.norm();
    out.descriptors.row(j) = l2 > 0 ? Eigen::RowVectorXf(r / l2) : r;
  }
  return out;
}

/// SIFT features of a frame: frame_points() within `range`, then sift_features() on its colour.
/// @throws c2f::invalid_argument when the frame has no colour image (or as frame_points())
inline SiftFeatures sift_features(const RgbdFrame& frame, const SiftParams& params = {}, const DepthRange& range = {}) {
  ::c2f::detail::require(!frame.color.empty(), "sift_features: frame '", frame.name, "' has no colour image");
  return sift_features(frame.color, frame_points(frame, range), params);
}

}  // namespace c2f::opencv
