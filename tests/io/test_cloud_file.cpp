// The checks of PCD and PLY headers before any reader trusts them (c2f/io/cloud_file.hpp): each bad input
// kind is refused with a message that names the file and the problem, in bounded time and memory.
#include <catch2/catch.hpp>
#include <cstring>
#include <string>

#include "c2f/io/cloud_file.hpp"

using c2f::io::parse_pcd_header;
using c2f::io::parse_ply_header;

namespace {

std::string pcd(const std::string& fields, const std::string& size, const std::string& type, const std::string& count,
                const std::string& width, const std::string& data, const std::string& points = "") {
  return "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS " + fields + "\nSIZE " + size + "\nTYPE " +
         type + "\nCOUNT " + count + "\nWIDTH " + width + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
         (points.empty() ? width : points) + "\nDATA " + data + "\n";
}

/// The header's message on `bytes` (empty when it passes).
std::string pcd_error(const std::string& bytes, std::uint64_t size = 0) {
  try {
    parse_pcd_header(bytes, size ? size : bytes.size(), "f.pcd");
  } catch (const c2f::invalid_argument& e) {
    return e.what();
  }
  return {};
}

std::string ply_error(const std::string& bytes) {
  try {
    parse_ply_header(bytes, bytes.size(), "f.ply");
  } catch (const c2f::invalid_argument& e) {
    return e.what();
  }
  return {};
}

}  // namespace

TEST_CASE("PCD headers: the valid ones parse, with their fields, sizes and data offset", "[io][cloud_file]") {
  const std::string head = pcd("x y z rgba", "4 4 4 4", "F F F U", "1 1 1 1", "2", "ascii");
  const auto h = parse_pcd_header(head + "1 2 3 4\n5 6 7 8\n", head.size() + 16, "f.pcd");
  CHECK(h.fields.size() == 4);
  CHECK(h.points == 2);
  CHECK(h.point_step == 16);
  CHECK(h.data == "ascii");
  CHECK(h.data_offset == head.size());
  CHECK(h.find("rgba") == 3);
  // binary: the data must be there
  const std::string bin = pcd("x y z", "4 4 4", "F F F", "1 1 1", "10", "binary");
  CHECK(pcd_error(bin + std::string(120, '\0')).empty());
  // a SHOT-like field of 352 floats, COUNT omitted elsewhere (defaults to 1)
  const std::string shot =
      "FIELDS x y z descriptor\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 352\nWIDTH 1\nDATA binary\n";
  CHECK(pcd_error(shot + std::string(4 * 355, '\0')).empty());
  const std::string no_count = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nDATA ascii\n";
  CHECK(pcd_error(no_count + "1 2 3\n").empty());
}

TEST_CASE("PCD headers: every malformed, truncated or oversized claim is refused by name", "[io][cloud_file]") {
  using Catch::Contains;
  CHECK_THAT(pcd_error(""), Contains("f.pcd") && Contains("no DATA line"));
  CHECK_THAT(pcd_error("hello world\nthis is text\n"), Contains("not a PCD file"));
  std::string random(3000, '\0');
  for (std::size_t i = 0; i < random.size(); ++i) random[i] = char((i * 7919 + 13) % 251);
  CHECK_THAT(pcd_error(random), Contains("f.pcd"));
  CHECK_THAT(pcd_error(std::string(100000, 'x')), Contains("no DATA line"));  // the header is bounded
  CHECK_THAT(pcd_error(pcd("x y z", "4 4 4", "F F F", "1 1 1", "-5", "ascii")), Contains("'-5' is not a whole number"));
  CHECK_THAT(pcd_error(pcd("x y z", "4 4 4", "F F F", "1 1 1", "1e9", "ascii")), Contains("not a whole number"));
  CHECK_THAT(pcd_error(pcd("x y z", "4 4 4", "F F F", "1 1 1000000000", "1", "ascii")), Contains("COUNT"));
  CHECK_THAT(pcd_error(pcd("x y z", "4 4", "F F F", "1 1 1", "1", "ascii")), Contains("3 FIELDS but 2 SIZE"));
  CHECK_THAT(pcd_error(pcd("x y z", "4 4 3", "F F F", "1 1 1", "1", "ascii")), Contains("SIZE 3"));
  CHECK_THAT(pcd_error(pcd("x y z", "4 4 4", "F F Q", "1 1 1", "1", "ascii")), Contains("TYPE 'Q'"));
  CHECK_THAT(pcd_error(pcd("x y z", "1 4 4", "U F F", "1 1 1", "1", "ascii")),
             Contains("field 'x' must be one 4-byte value"));
  CHECK_THAT(pcd_error(pcd("x x z", "4 4 4", "F F F", "1 1 1", "1", "ascii")), Contains("'x' appears twice"));
  CHECK_THAT(pcd_error(pcd("x y z", "4 4 4", "F F F", "1 1 1", "0", "ascii", "7")), Contains("POINTS 7"));
  CHECK_THAT(pcd_error(pcd("x y z", "4 4 4", "F F F", "1 1 1", "1", "json")), Contains("DATA must be"));
  // the keys in the format's order, each once: PCL's reader acts on each line as it comes, so a first POINTS line
  // (2^31 points of 16 bytes: 32 GiB) or a COUNT after POINTS (a buffer too small for the points it then writes)
  // is not what this check would read; FIELDS and COLUMNS are one key
  const std::string twice = pcd("x y z w", "4 4 4 4", "F F F F", "1 1 1 1", "1", "ascii", "2147483644\nPOINTS 1");
  CHECK_THAT(pcd_error(twice + "1 2 3 4\n"), Contains("f.pcd") && Contains("a second POINTS line"));
  CHECK_THAT(pcd_error("FIELDS x y z\nCOLUMNS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n"),
             Contains("a second FIELDS line"));
  const std::string late_count =
      "FIELDS x y z a\nSIZE 4 4 4 4\nTYPE F F F F\nWIDTH 1\nPOINTS 1\nCOUNT 1 1 1 2\nDATA ascii\n1 2 3 4 5\n";
  CHECK_THAT(pcd_error(late_count), Contains("the header's COUNT line comes after its POINTS line"));
  CHECK_THAT(pcd_error("FIELDS x y z\nPOINTS 1\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n"),
             Contains("SIZE line comes after its POINTS line"));
  CHECK_THAT(pcd_error("WIDTH 1\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nDATA ascii\n1 2 3\n"),
             Contains("FIELDS line comes after its WIDTH line"));
  CHECK(pcd_error("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n").empty());  // in order
  // binary: a header claiming ten million points in a small file
  const std::string big = pcd("x y z", "4 4 4", "F F F", "1 1 1", "10000000", "binary");
  CHECK_THAT(pcd_error(big + std::string(64, '\0')), Contains("is truncated") && Contains("10000000 points"));
  // a billion: over FileLimits::max_bytes even where the file would be large enough
  const std::string huge = pcd("x y z", "4 4 4", "F F F", "1 1 1", "1000000000", "binary");
  CHECK_THAT(pcd_error(huge, std::uint64_t{1} << 40), Contains("over the limit"));
  // ascii: a million points claimed, ten lines given
  const std::string asc = pcd("x y z", "4 4 4", "F F F", "1 1 1", "1000000", "ascii");
  CHECK_THAT(pcd_error(asc + std::string(60, '1')), Contains("is truncated"));
}

TEST_CASE("binary_compressed PCD: the sizes after the header are checked against the file and LZF's bound",
          "[io][cloud_file]") {
  using Catch::Contains;
  const std::string head = pcd("x y z", "4 4 4", "F F F", "1 1 1", "100000", "binary_compressed");
  auto with_sizes = [&](std::uint32_t compressed, std::uint32_t raw, std::size_t payload) {
    std::string s = head;
    char b[8];
    std::memcpy(b, &compressed, 4);
    std::memcpy(b + 4, &raw, 4);
    return s + std::string(b, 8) + std::string(payload, '\0');
  };
  CHECK(pcd_error(with_sizes(20000, 1200000, 20000)).empty());
  CHECK_THAT(pcd_error(with_sizes(20000, 1200000, 100)), Contains("20000 compressed bytes claimed"));
  // a 2 KB file whose header claims 4 GB: refused before anything is decompressed
  CHECK_THAT(pcd_error(with_sizes(2000, 4000000000u, 2000)), Contains("uncompressed bytes claimed"));
  CHECK_THAT(pcd_error(with_sizes(2000, 1200000, 2000)), Contains("cannot hold"));
  CHECK_THAT(pcd_error(head), Contains("no compressed sizes"));
}

TEST_CASE("PLY headers: counts are whole numbers that the file's bytes can hold", "[io][cloud_file]") {
  using Catch::Contains;
  const std::string head =
      "ply\nformat binary_little_endian 1.0\ncomment c2f\nelement vertex 2\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
      "end_header\n";
  const auto h = parse_ply_header(head + std::string(24 + 13, '\0'), head.size() + 37, "f.ply");
  REQUIRE(h.elements.size() == 2);
  CHECK(h.find("vertex")->count == 2);
  CHECK(h.find("face")->properties[0].list);
  CHECK(h.data_offset == head.size());
  CHECK_THAT(ply_error(head), Contains("is truncated"));
  CHECK_THAT(ply_error("solid cube\n"), Contains("not a PLY file"));
  CHECK_THAT(ply_error("ply\nformat ascii 1.0\nelement vertex 1e11\nproperty float x\nend_header\n"),
             Contains("'1e11' is not a whole number"));
  CHECK_THAT(ply_error("ply\nformat ascii 1.0\nelement junk 1000000000000000000\nend_header\n"),
             Contains("over the limit"));
  CHECK_THAT(ply_error("ply\nformat ascii 1.0\nelement junk 4000000000\nend_header\n"), Contains("no properties"));
  CHECK_THAT(ply_error("ply\nformat ascii 1.0\nelement vertex 100000000\nproperty float x\nend_header\n1\n"),
             Contains("claims 100000000 records"));
  CHECK_THAT(ply_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n1\n"),
             Contains("unknown PLY type"));
  CHECK_THAT(ply_error("ply\nformat binary_middle_endian 1.0\nend_header\n"), Contains("format line"));
  CHECK_THAT(ply_error("ply\nformat ascii 1.0\nproperty float x\nend_header\n"), Contains("before any element"));
  CHECK_THAT(ply_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"), Contains("no end_header"));
}

TEST_CASE("PCD: point data that PCL's reader would take for more header is refused (a fuzzer's find)",
          "[io][cloud_file]") {
  using Catch::Contains;
  // PCL reads on past DATA while lines begin with its keys: here a second COLUMNS line in the binary data
  // made it re-read the fields from the points (a heap overflow in PCL, then an abort)
  const std::string head = pcd("x y z", "4 4 4", "F F F", "1 1 1", "2", "binary");
  std::string data = "COLUMNS" + std::string(17, '\0');
  CHECK_THAT(pcd_error(head + data), Contains("begins with 'COLUMNS'"));
  CHECK_THAT(pcd_error(head + "\n\n  POINTS" + std::string(16, '\0')), Contains("begins with 'POINTS'"));
  // comments and empty lines are read on through, as PCL does; data that begins otherwise is fine
  CHECK_THAT(pcd_error(head + "#\n\nDATA" + std::string(24, '\0')), Contains("begins with 'DATA'"));
  CHECK(pcd_error(head + "#\n" + std::string(22, '\1')).empty());
  // control characters in a header line (readers split such lines differently)
  CHECK_THAT(pcd_error(pcd("x y\rw z", "4 4 4", "F F F", "1 1 1", "1", "ascii") + "1 2 3\n"), Contains("control"));
}

TEST_CASE("PCD: a header line of white space ends PCL's header early, so it is refused (a fuzzer's find)",
          "[io][cloud_file]") {
  using Catch::Contains;
  // PCL skips empty lines but stops at a line of blanks (or a lone '\r'): the header a second copy
  // below it declares was then not what PCL read, and PCL went on to read points it had no fields for
  const std::string head = pcd("x y z", "4 4 4", "F F F", "1 1 1", "1", "ascii");
  CHECK_THAT(pcd_error("# c\n\t\n" + head + "1 2 3\n"), Contains("white space only"));
  CHECK_THAT(pcd_error("# c\n\r\n" + head + "1 2 3\n"), Contains("white space only"));
  CHECK(pcd_error("# c\n\n\n" + head + "1 2 3\n").empty());  // empty lines are skipped by both
  // CRLF line ends are read as PCL reads them
  std::string crlf = head;
  for (std::size_t i = crlf.find('\n'); i != std::string::npos; i = crlf.find('\n', i + 2)) crlf.insert(i, "\r");
  CHECK(pcd_error(crlf + "1 2 3\r\n").empty());
}
