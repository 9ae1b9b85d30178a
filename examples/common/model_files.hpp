#pragma once
// What `c2f build-model` writes and reads back: the model PCD (one labelled surface per view) and the
// camera trajectory (../shared/data/rgbd_sequence/trajectory.log's format). OpenCV-free, so that the
// PCL side (`c2f train`) and the tests can use it; the building itself is c2f/opencv/model_building.hpp.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace c2f::workflow {

/// One surface of a model file: points and normals in the model frame, colour, its view label.
struct LabelledSurface {
  std::uint32_t label = 0;
  Eigen::Matrix3Xf points, normals;
  std::vector<std::array<std::uint8_t, 3>> rgb;  ///< empty: no colour
};

/// Writes a binary PCD with fields x y z rgb normal_x normal_y normal_z label (one label per surface),
/// atomically (a temporary file renamed into place). @throws c2f::invalid_argument when it cannot be written
void write_model_pcd(const std::string& file, const std::vector<LabelledSurface>& surfaces);

/// Writes poses as trajectory.log: per pose a line "id id id+1" and 4 rows of the 4x4 matrix.
void write_trajectory(const std::string& file, const std::vector<std::size_t>& ids,
                      const std::vector<Eigen::Matrix4d>& poses);
/// Reads a trajectory.log: ids (the first number of each header line) and poses.
/// @throws c2f::invalid_argument on a missing file or a malformed entry
void read_trajectory(const std::string& file, std::vector<std::size_t>& ids, std::vector<Eigen::Matrix4d>& poses);

}  // namespace c2f::workflow
