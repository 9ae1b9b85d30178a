// libFuzzer harness: the database reader (c2f/io/database_file.hpp), on any bytes. Each input is read as
// given, then with its header's payload size and checksum made right, so that mutations reach the
// records behind the checksum; a database that reads has its stored graphs loaded (GraphIndex::load, over
// the rows they are of) and searched, and its rows are merged from the bytes in place as well (the loader's
// path in SceneRecognizer), which must give the same rows.
#include <cstring>
#include <memory>
#include <vector>

#include "c2f/io/database_file.hpp"
#include "c2f/search/graph_index.hpp"
#include "fuzz_common.hpp"

namespace {
void read_and_search(const char* bytes, std::size_t size) {
  const c2f::TrainedModels m = c2f::parse_trained_models(bytes, size, "fuzz.c2f");
  for (const c2f::PpfModel& t : m.structures.ppf)  // a stored PPF table that loads votes within its bounds
    if (t.size() > 0) (void)t.hypotheses(t.sampled_points(), t.sampled_normals());
  for (const c2f::StoredGraph& g : m.graphs)
    c2f::fuzz::expect_clear_error_or_result([&] {
      m.with_merged_rows(g.type, [&](c2f::DescriptorView rows) {
        const c2f::GraphIndex index = c2f::GraphIndex::load(g.bytes, rows, "fuzz.c2f");
        const c2f::DescriptorView queries(rows.data(), std::min<Eigen::Index>(rows.rows(), 4), rows.cols());
        const auto found = c2f::traits::knn_search_batch(index, queries, 3, 1);
        for (std::size_t q = 0; q < found.num_queries; ++q)
          for (std::size_t j = 0; j < found.found[q]; ++j)
            if (found.indices_of(q)[j] >= std::size_t(rows.rows())) __builtin_trap();  // a row that is not there
      });
    });
}

/// The rows merged from the bytes in place (as SceneRecognizer loads a file) are the rows the copying reader
/// merges, wherever both read.
void merge_in_place(const char* bytes, std::size_t size) {
  c2f::detail::RowsInPlace rows;
  const c2f::TrainedModels m = c2f::detail::parse_trained_models(bytes, size, "fuzz.c2f", &rows);
  const c2f::TrainedModels copied = c2f::parse_trained_models(bytes, size, "fuzz.c2f");
  for (std::size_t type = 0; type < rows.size(); ++type) {
    std::vector<float> merged;
    bool in_place_ok = false, copied_ok = false, copied_empty = true;
    c2f::fuzz::expect_clear_error_or_result([&] {
      c2f::FeatureDatabaseBuilder b;
      c2f::detail::add_rows_in_place(m, type, rows, b);
      if (b.num_surfaces() > 0)
        b.build([&](c2f::DescriptorView v) {
          merged.assign(v.data(), v.data() + v.size());
          return c2f::AnyIndex();
        });
      in_place_ok = true;
    });
    c2f::fuzz::expect_clear_error_or_result([&] {  // kept in place where the rows are one block (format 5)
      c2f::FeatureDatabaseBuilder b;
      c2f::detail::add_rows_in_place(m, type, rows, b);
      b.keep_rows_in_place(std::shared_ptr<const void>(bytes, [](const void*) {}));  // the bytes outlive the call
      if (b.num_surfaces() > 0) {
        const auto db = b.build([](c2f::DescriptorView) { return c2f::AnyIndex(); });
        if (std::size_t(db.descriptors().size()) != merged.size() ||
            std::memcmp(db.descriptors().data(), merged.data(), merged.size() * 4) != 0)
          __builtin_trap();  // the view holds other rows than the copy
      }
    });
    c2f::fuzz::expect_clear_error_or_result([&] {
      copied_empty = !copied.with_merged_rows(type, [&](c2f::DescriptorView v) {
        if (std::size_t(v.size()) != merged.size() || std::memcmp(v.data(), merged.data(), merged.size() * 4) != 0)
          __builtin_trap();  // the two readers merge other rows
      });
      copied_ok = true;
    });
    if (in_place_ok != copied_ok || (copied_ok && copied_empty != merged.empty()))
      __builtin_trap();  // one reader refuses what the other takes
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const char* bytes = reinterpret_cast<const char*>(data);
  c2f::fuzz::expect_clear_error_or_result([&] { read_and_search(bytes, size); });
  const std::size_t header = 28;  // magic, version, payload size, checksum
  if (size < header) return 0;
  std::vector<char> fixed(bytes, bytes + size);
  std::memcpy(fixed.data(), c2f::detail::db_magic, 8);
  std::uint32_t version;  // the checksum's kind follows the version (FNV-1a bytes up to 3, words from 4, chunks from 5)
  std::memcpy(&version, fixed.data() + 8, 4);
  const std::uint64_t payload = size - header,
                      sum = c2f::detail::payload_checksum(fixed.data() + header, payload, version);
  std::memcpy(fixed.data() + 12, &payload, 8);
  std::memcpy(fixed.data() + 20, &sum, 8);
  c2f::fuzz::expect_clear_error_or_result([&] { read_and_search(fixed.data(), size); });
  c2f::fuzz::expect_clear_error_or_result([&] { merge_in_place(fixed.data(), size); });
  return 0;
}
