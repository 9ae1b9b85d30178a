// The definitions of c2f/pcl/workflow.hpp compiled once, for the c2f tool, the tests and the benchmarks: their
// target (c2f_pcl_workflow) defines C2F_SEPARATE_COMPILATION for everything that links it, so that PCL's headers
// are parsed here and by the translation units that use PCL themselves only.
#include "c2f/pcl/impl/workflow.hpp"
