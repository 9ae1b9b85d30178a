// libFuzzer harness: PCD and PLY files. The header checks run from memory; an input whose header passes
// goes on, as a file, through the whole loading path: PCL's reader, the record check, the conversions.
#include <pcl/console/print.h>
#include <pcl/point_types.h>

#include "c2f/io/cloud_file.hpp"
#include "c2f/pcl/io.hpp"
#include "fuzz_common.hpp"

// PCL's readers print a warning for most malformed inputs: silenced (stderr on every input slows the harness)
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const bool ply = bytes.substr(0, 3) == "ply";
  try {
    if (ply)
      c2f::io::parse_ply_header(bytes, size, "fuzz.ply");
    else
      c2f::io::parse_pcd_header(bytes, size, "fuzz.pcd");
  } catch (const c2f::invalid_argument&) {
    return 0;  // refused before any reader saw it: the same check refuses it in load_blob
  }
  const std::string path = c2f::fuzz::as_file(data, size, ply ? "input.ply" : "input.pcd");
  c2f::fuzz::expect_clear_error_or_result([&] {
    const auto blob = c2f::pcl_adapter::load_blob(path);
    blob.to_cloud<pcl::PointXYZRGBA>();
    blob.to_cloud<pcl::PointNormal>();
    if (blob.has_field("label")) blob.to_cloud<pcl::Label>();
  });
  return 0;
}
