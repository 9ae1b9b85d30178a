#pragma once
// The process's memory as Linux reports it, for the benchmarks: resident now, and the peak since reset_peak().
#include <fstream>
#include <string>

namespace c2f::bench {

/// A memory figure of /proc/self/status [MB]: "VmRSS" (resident now) or "VmHWM" (peak since the last
/// reset_peak()); 0 where there is none (not Linux).
inline double status_mb(const std::string& field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(field + ":", 0) == 0) return std::stod(line.substr(field.size() + 1)) / 1024.0;
  return 0;
}
inline double current_mb() { return status_mb("VmRSS"); }
inline double peak_mb() { return status_mb("VmHWM"); }
/// Resets VmHWM to the resident size now (Linux 4.0+).
inline void reset_peak() { std::ofstream("/proc/self/clear_refs") << "5"; }

}  // namespace c2f::bench
