// libFuzzer harness: the database reader (c2f/io/database_file.hpp), on any bytes. Each input is read as
// given, then with its header's payload size and checksum made right, so that mutations reach the
// records behind the checksum.
#include <cstring>
#include <vector>

#include "c2f/io/database_file.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const char* bytes = reinterpret_cast<const char*>(data);
  c2f::fuzz::expect_clear_error_or_result([&] { c2f::parse_trained_models(bytes, size, "fuzz.c2f"); });
  const std::size_t header = 28;  // magic, version, payload size, checksum
  if (size < header) return 0;
  std::vector<char> fixed(bytes, bytes + size);
  std::memcpy(fixed.data(), c2f::detail::db_magic, 8);
  const std::uint64_t payload = size - header, sum = c2f::detail::fnv1a64(fixed.data() + header, payload);
  std::memcpy(fixed.data() + 12, &payload, 8);
  std::memcpy(fixed.data() + 20, &sum, 8);
  c2f::fuzz::expect_clear_error_or_result([&] { c2f::parse_trained_models(fixed.data(), size, "fuzz.c2f"); });
  return 0;
}
