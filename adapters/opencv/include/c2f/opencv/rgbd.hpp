#pragma once
/// @file
/// RGB-D frames for OpenCV users: a colour image, a depth image with its scale, pinhole intrinsics;
/// reading them (Open3D / TUM style folders: `color/`, `depth/`, a camera JSON), back-projection to an
/// organized point image (CV_32FC3, NaN where the depth is invalid or out of range), and per-pixel
/// normals from that image. Conversion to PCL clouds is in c2f/opencv/pcl.hpp (needs both adapters).

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "c2f/core/error.hpp"

namespace c2f::opencv {

/// Pinhole intrinsics of a depth-registered colour camera [pixels].
struct Intrinsics {
  int width = 640, height = 480;
  double fx = 525.0, fy = 525.0, cx = 319.5, cy = 239.5;
  /// The pixel (u, v) of a camera-frame point (z > 0).
  Eigen::Vector2d project(const Eigen::Vector3d& p) const { return {fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy}; }
};

/// One RGB-D frame: colour (CV_8UC3, BGR as cv::imread gives it) and depth registered to it.
struct RgbdFrame {
  cv::Mat color;               ///< CV_8UC3 BGR, height x width (may be empty: no colour)
  cv::Mat depth;               ///< CV_16UC1 (raw units, see depth_scale) or CV_32FC1 [m]; 0 or NaN = invalid
  double depth_scale = 1000.;  ///< raw depth units per metre for CV_16U (1000: millimetres); ignored for CV_32F
  Intrinsics intrinsics;
  std::string name;  ///< where it came from (file stem), for messages
};

/// Parameters of frame_points().
struct DepthRange {
  float min_depth = 0.1f;  ///< nearer depth is invalid [m]
  float max_depth = 4.0f;  ///< farther depth is dropped ("too far") [m]
};

namespace detail {
inline void check_frame(const RgbdFrame& f, const char* fn) {
  ::c2f::detail::require(!f.depth.empty(), fn, "frame '", f.name, "' has no depth image");
  ::c2f::detail::require(f.depth.type() == CV_16UC1 || f.depth.type() == CV_32FC1, fn, "frame '", f.name,
                         "': depth must be CV_16UC1 or CV_32FC1");
  ::c2f::detail::require(f.depth.cols == f.intrinsics.width && f.depth.rows == f.intrinsics.height, fn, "frame '",
                         f.name, "': depth is ", f.depth.cols, "x", f.depth.rows, " but the intrinsics say ",
                         f.intrinsics.width, "x", f.intrinsics.height);
  ::c2f::detail::require(f.color.empty() || (f.color.type() == CV_8UC3 && f.color.size() == f.depth.size()), fn,
                         "frame '", f.name, "': colour must be CV_8UC3 of the depth's size");
  ::c2f::detail::require(
      f.intrinsics.fx > 0 && f.intrinsics.fy > 0 && std::isfinite(f.intrinsics.cx) && std::isfinite(f.intrinsics.cy),
      fn, "frame '", f.name, "': focal lengths must be > 0");
  ::c2f::detail::require(f.depth.type() == CV_32FC1 || f.depth_scale > 0, fn, "frame '", f.name,
                         "': depth_scale must be > 0");
}
}  // namespace detail

/// Depth of pixel (u, v) in metres, NaN when invalid.
inline float depth_at(const RgbdFrame& f, int u, int v) {
  if (f.depth.type() == CV_16UC1) {
    const std::uint16_t d = f.depth.at<std::uint16_t>(v, u);
    return d == 0 ? std::numeric_limits<float>::quiet_NaN() : float(double(d) / f.depth_scale);
  }
  const float d = f.depth.at<float>(v, u);
  return (d > 0 && std::isfinite(d)) ? d : std::numeric_limits<float>::quiet_NaN();
}

/// The organized point image of a frame: CV_32FC3, (x, y, z) in the camera frame [m] per pixel, NaN
/// where the depth is missing or outside `range`.
/// @throws c2f::invalid_argument on an empty depth, a type other than CV_16U / CV_32F, or sizes that
///         disagree with the intrinsics
inline cv::Mat frame_points(const RgbdFrame& f, const DepthRange& range = {}) {
  detail::check_frame(f, "frame_points: ");
  const float nan = std::numeric_limits<float>::quiet_NaN();
  cv::Mat xyz(f.depth.size(), CV_32FC3);
  const Intrinsics& K = f.intrinsics;
  for (int v = 0; v < xyz.rows; ++v)
    for (int u = 0; u < xyz.cols; ++u) {
      const float z = depth_at(f, u, v);
      cv::Vec3f& p = xyz.at<cv::Vec3f>(v, u);
      if (!(z >= range.min_depth && z <= range.max_depth)) {
        p = cv::Vec3f(nan, nan, nan);
        continue;
      }
      p = cv::Vec3f(float((u - K.cx) * z / K.fx), float((v - K.cy) * z / K.fy), z);
    }
  return xyz;
}

inline bool valid_point(const cv::Vec3f& p) { return std::isfinite(p[2]); }

/// The normal at pixel (u, v) of an organized point image: the smallest principal direction of the
/// valid points within `radius_px` pixels and `max_distance` metres of the centre, turned towards the
/// camera. NaN when the centre is invalid or fewer than 5 points qualify.
/// @throws c2f::invalid_argument when xyz is not CV_32FC3, (u, v) lies outside it, or a parameter is not > 0
inline Eigen::Vector3f organized_normal(const cv::Mat& xyz, int u, int v, int radius_px = 3,
                                        float max_distance = 0.02f) {
  ::c2f::detail::require(xyz.type() == CV_32FC3, "organized_normal: the point image must be CV_32FC3");
  ::c2f::detail::require(u >= 0 && v >= 0 && u < xyz.cols && v < xyz.rows, "organized_normal: pixel (", u, ", ", v,
                         ") lies outside the ", xyz.cols, "x", xyz.rows, " image");
  ::c2f::detail::require(radius_px > 0 && max_distance > 0, "organized_normal: radius_px and max_distance must be > 0");
  const Eigen::Vector3f none = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
  const cv::Vec3f& c = xyz.at<cv::Vec3f>(v, u);
  if (!valid_point(c)) return none;
  const Eigen::Vector3d centre(c[0], c[1], c[2]);
  // sums of the centred offsets (better conditioned) and of their products, one scalar each: the
  // window holds up to (2 radius + 1)^2 points, and this runs for every grid point of every frame
  double sx = 0, sy = 0, sz = 0, sxx = 0, sxy = 0, sxz = 0, syy = 0, syz = 0, szz = 0;
  int n = 0;
  const double max_sq = double(max_distance) * max_distance;
  const int y0 = std::max(0, v - radius_px), y1 = std::min(xyz.rows - 1, v + radius_px);
  const int x0 = std::max(0, u - radius_px), x1 = std::min(xyz.cols - 1, u + radius_px);
  for (int y = y0; y <= y1; ++y) {
    const cv::Vec3f* row = xyz.ptr<cv::Vec3f>(y);
    for (int x = x0; x <= x1; ++x) {
      const cv::Vec3f& q = row[x];
      if (!valid_point(q)) continue;
      const double dx = double(q[0]) - centre.x(), dy = double(q[1]) - centre.y(), dz = double(q[2]) - centre.z();
      if (dx * dx + dy * dy + dz * dz > max_sq) continue;
      sx += dx, sy += dy, sz += dz;
      sxx += dx * dx, sxy += dx * dy, sxz += dx * dz, syy += dy * dy, syz += dy * dz, szz += dz * dz;
      ++n;
    }
  }
  if (n < 5) return none;
  const Eigen::Vector3d mean = Eigen::Vector3d(sx, sy, sz) / n;
  Eigen::Matrix3d sq;
  sq << sxx, sxy, sxz, sxy, syy, syz, sxz, syz, szz;
  const Eigen::Matrix3d cov = sq / n - mean * mean.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Vector3d nrm = es.eigenvectors().col(0);
  if (!nrm.allFinite() || es.eigenvalues()(1) <= 0) return none;  // a line or a single point: no plane
  if (nrm.dot(centre) > 0) nrm = -nrm;                            // towards the camera at the origin
  return nrm.cast<float>();
}

/// Reads an Open3D PinholeCameraIntrinsic JSON (`width`, `height`, `intrinsic_matrix`: 9 numbers,
/// column-major, as ../shared/data/rgbd_sequence/camera_primesense.json).
/// @throws c2f::invalid_argument on a missing file or missing / malformed entries
inline Intrinsics read_camera_json(const std::string& file) {
  const char* fn = "read_camera_json: ";
  ::c2f::detail::require(std::filesystem::is_regular_file(file), fn, "'", file, "': no such file");
  cv::FileStorage fs;
  try {
    fs.open(file, cv::FileStorage::READ | cv::FileStorage::FORMAT_JSON);
  } catch (const cv::Exception& e) {
    ::c2f::detail::throw_invalid(fn, "'", file, "' is not valid JSON: ", e.what());
  }
  ::c2f::detail::require(fs.isOpened(), fn, "cannot read '", file, "'");
  Intrinsics K;
  const cv::FileNode w = fs["width"], h = fs["height"], m = fs["intrinsic_matrix"];
  ::c2f::detail::require(w.isInt() && h.isInt(), fn, "'", file, "' has no integer width and height");
  ::c2f::detail::require(m.isSeq() && m.size() == 9, fn, "'", file, "' needs 'intrinsic_matrix' with 9 numbers");
  K.width = int(w);
  K.height = int(h);
  std::vector<double> a;
  for (const auto& x : m) a.push_back(x.real());
  K.fx = a[0];
  K.fy = a[4];
  K.cx = a[6];
  K.cy = a[7];
  ::c2f::detail::require(K.width > 0 && K.height > 0 && K.fx > 0 && K.fy > 0, fn, "'", file,
                         "': width, height, fx and fy must be > 0");
  return K;
}

/// Reads one frame: a colour image (any format cv::imread reads; may be "" for none) and a depth
/// image (16-bit PNG in 1/depth_scale metres, or a 32-bit float image in metres).
/// @throws c2f::invalid_argument when a file is missing or unreadable, or the sizes disagree
inline RgbdFrame read_rgbd_frame(const std::string& color_file, const std::string& depth_file,
                                 const Intrinsics& intrinsics, double depth_scale = 1000.0) {
  const char* fn = "read_rgbd_frame: ";
  RgbdFrame f;
  f.name = std::filesystem::path(depth_file).stem().string();
  f.intrinsics = intrinsics;
  f.depth_scale = depth_scale;
  ::c2f::detail::require(std::filesystem::is_regular_file(depth_file), fn, "'", depth_file, "': no such file");
  f.depth = cv::imread(depth_file, cv::IMREAD_ANYDEPTH);
  ::c2f::detail::require(!f.depth.empty(), fn, "cannot decode depth image '", depth_file, "'");
  if (f.depth.type() == CV_64FC1) f.depth.convertTo(f.depth, CV_32FC1);
  if (!color_file.empty()) {
    ::c2f::detail::require(std::filesystem::is_regular_file(color_file), fn, "'", color_file, "': no such file");
    f.color = cv::imread(color_file, cv::IMREAD_COLOR);
    ::c2f::detail::require(!f.color.empty(), fn, "cannot decode colour image '", color_file, "'");
  }
  detail::check_frame(f, fn);
  return f;
}

/// Reads the frames of a folder laid out as ../shared/data/rgbd_sequence: `color/` and `depth/` with
/// one image per frame (paired in name order, the counts must agree) and one camera JSON (`*.json`)
/// in the folder. Without a JSON, `fallback` intrinsics are used.
/// @throws c2f::invalid_argument on a missing folder, no frames, counts that differ, or unreadable files
inline std::vector<RgbdFrame> read_rgbd_folder(const std::string& dir, double depth_scale = 1000.0,
                                               const Intrinsics* fallback = nullptr) {
  namespace fs = std::filesystem;
  const char* fn = "read_rgbd_folder: ";
  ::c2f::detail::require(fs::is_directory(dir), fn, "'", dir, "' is not a folder");
  auto images = [&](const char* sub) {
    std::vector<std::string> out;
    const fs::path p = fs::path(dir) / sub;
    ::c2f::detail::require(fs::is_directory(p), fn, "'", dir, "' has no '", sub, "/' folder");
    for (const auto& e : fs::directory_iterator(p)) {
      std::string ext = e.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
      if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".tiff" || ext == ".exr"))
        out.push_back(e.path().string());
    }
    std::sort(out.begin(), out.end());
    return out;
  };
  const std::vector<std::string> color = images("color"), depth = images("depth");
  ::c2f::detail::require(!depth.empty(), fn, "'", dir, "/depth' holds no image");
  ::c2f::detail::require(color.size() == depth.size(), fn, "'", dir, "' has ", color.size(), " colour but ",
                         depth.size(), " depth images");
  std::vector<std::string> json;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".json") json.push_back(e.path().string());
  std::sort(json.begin(), json.end());
  ::c2f::detail::require(!json.empty() || fallback, fn, "'", dir, "' has no camera JSON");
  const Intrinsics K = json.empty() ? *fallback : read_camera_json(json.front());
  std::vector<RgbdFrame> frames;
  for (std::size_t i = 0; i < depth.size(); ++i) frames.push_back(read_rgbd_frame(color[i], depth[i], K, depth_scale));
  return frames;
}

}  // namespace c2f::opencv
