#pragma once
/// @file
/// The PCL cloud behind workflow::Scene (c2f/pcl/workflow.hpp), for code that works on it with PCL.
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

namespace c2f::workflow {

using PointT = pcl::PointXYZRGBA;

struct SceneCloud {
  pcl::PointCloud<PointT>::Ptr points;
};

}  // namespace c2f::workflow

#include "c2f/pcl/workflow.hpp"
