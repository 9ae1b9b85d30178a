#pragma once
// Shared by the libFuzzer harnesses: the input written to a file of this process (the readers under test
// take paths), and the rule that only c2f::invalid_argument may leave a reader. Any other exception, a
// crash, a sanitizer report, a leak, over 1 GB or over 10 s per input is a finding (see docs/fuzzing.md).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "c2f/core/error.hpp"

namespace c2f::fuzz {

/// Writes the bytes to a file named `name` in a folder of this process and returns its path.
inline std::string as_file(const std::uint8_t* data, std::size_t size, const std::string& name) {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path shm = "/dev/shm";  // memory-backed where there is one
    const auto base = std::filesystem::is_directory(shm) ? shm : std::filesystem::temp_directory_path();
    auto d = base / ("c2f_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  const std::string path = (dir / name).string();
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), std::streamsize(size));
  return path;
}

/// Runs the reader; a c2f::invalid_argument (the clear error every bad input must give) is the expected outcome.
template <class Read>
void expect_clear_error_or_result(Read read) {
  try {
    read();
  } catch (const c2f::invalid_argument&) {
  }
}

}  // namespace c2f::fuzz
