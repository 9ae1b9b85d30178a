#pragma once
// The PCL cloud behind workflow::Scene, for the translation units that already parse PCL's headers
// (pcl_workflow.cpp, the PCL baseline benchmark).
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "pcl_workflow.hpp"

namespace c2f::workflow {

using PointT = pcl::PointXYZRGBA;

struct Scene::Cloud {
  pcl::PointCloud<PointT>::Ptr points;
};

}  // namespace c2f::workflow
