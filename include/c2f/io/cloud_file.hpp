#pragma once
/// @file
/// Checks of PCD and PLY files before any reader trusts them: the header parsed strictly, every size, count
/// and offset bounded, and the data the header claims compared with the bytes the file has. A file that
/// passes cannot make a reader allocate more than its own size allows (or, for binary_compressed PCD, more
/// than LZF can expand it to, and never more than FileLimits::max_bytes). No PCL here: the PCL adapter
/// (c2f/pcl/io.hpp) and the mesh reader call these first, and the fuzzers run them from memory.

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <locale>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "c2f/core/error.hpp"

namespace c2f::io {

/// Bounds on what a cloud file may make a reader allocate.
struct FileLimits {
  /// Bytes of point data a file may decode to (binary_compressed PCD, any file's points x point size).
  std::uint64_t max_bytes = std::uint64_t{1} << 30;
  /// Bytes the header may take before its last line (DATA for PCD, end_header for PLY).
  std::size_t max_header_bytes = 1 << 16;
};

/// One field of a PCD file: name, bytes per value, type (I, U or F) and values per point.
struct PcdField {
  std::string name;
  std::uint32_t size = 0;
  char type = 'F';
  std::uint32_t count = 1;
};

/// The checked header of a PCD file.
struct PcdHeader {
  std::vector<PcdField> fields;
  std::uint64_t width = 0, height = 1, points = 0;
  std::string data;               ///< ascii, binary or binary_compressed
  std::uint64_t data_offset = 0;  ///< bytes before the point data
  std::uint64_t point_step = 0;   ///< bytes per point
  /// The index of the field of this name, or fields.size().
  std::size_t find(std::string_view name) const {
    for (std::size_t i = 0; i < fields.size(); ++i)
      if (fields[i].name == name) return i;
    return fields.size();
  }
};

/// One property of a PLY element: a scalar of `type`, or a list of `item_type` values counted by `type`.
struct PlyProperty {
  std::string name, type, item_type;
  bool list = false;
};

/// One element of a PLY file.
struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
  /// The index of the property of this name, or properties.size().
  std::size_t find(std::string_view prop) const {
    for (std::size_t i = 0; i < properties.size(); ++i)
      if (properties[i].name == prop) return i;
    return properties.size();
  }
};

/// The checked header of a PLY file.
struct PlyHeader {
  std::string format;  ///< ascii, binary_little_endian or binary_big_endian
  std::vector<PlyElement> elements;
  std::uint64_t data_offset = 0;  ///< bytes before the first element's data
  /// The element of this name, or nullptr.
  const PlyElement* find(std::string_view name) const {
    for (const auto& e : elements)
      if (e.name == name) return &e;
    return nullptr;
  }
};

namespace detail {

/// The header's lines: split at '\n' (as they are: a trailing '\r' kept), up to and including the line for
/// which `last` is true. Throws when that line does not come within the first max_bytes bytes.
template <class Last>
std::vector<std::string_view> header_lines(std::string_view bytes, std::size_t max_bytes, std::string_view file,
                                           const char* what, std::uint64_t& offset, Last last) {
  std::vector<std::string_view> lines;
  std::size_t pos = 0;
  while (pos < bytes.size() && pos <= max_bytes) {
    std::size_t end = bytes.find('\n', pos);
    const bool more = end != std::string_view::npos;
    if (!more) end = bytes.size();
    const std::string_view line = bytes.substr(pos, end - pos);  // as it is (a trailing '\r' kept)
    lines.push_back(line);
    pos = more ? end + 1 : end;
    if (last(line)) {
      offset = pos;
      return lines;
    }
  }
  c2f::detail::throw_invalid("'", file, "' is not a ", what, " file: no ",
                             what == std::string_view("PCD") ? "DATA" : "end_header", " line in its first ",
                             std::min(bytes.size(), max_bytes), " bytes");
}

/// The line without a trailing '\r'.
inline std::string_view strip_cr(std::string_view l) {
  if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
  return l;
}

/// The line's words (split at spaces and tabs).
inline std::vector<std::string_view> words(std::string_view line) {
  std::vector<std::string_view> w;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
    if (j > i) w.push_back(line.substr(i, j - i));
    i = j;
  }
  return w;
}

/// A decimal whole number of at most `max` (digits only: no sign, no exponent, no fraction).
inline std::uint64_t whole_number(std::string_view s, std::uint64_t max, std::string_view file, std::string_view what) {
  std::uint64_t v = 0;
  bool ok = !s.empty() && s.size() <= 20;
  for (char c : s) {
    if (c < '0' || c > '9') {
      ok = false;
      break;
    }
    const std::uint64_t d = std::uint64_t(c - '0');
    if (v > (max - d) / 10) {
      c2f::detail::throw_invalid("'", file, "': ", what, " ", s, " is over the limit of ", max);
    }
    v = v * 10 + d;
  }
  c2f::detail::require(ok, "'", file, "': ", what, " '", s, "' is not a whole number");
  return v;
}

/// True when the string is a finite decimal number (as a header's VIEWPOINT has).
inline bool finite_number(std::string_view s) {
  if (s.empty() || s.size() > 64) return false;
  std::string t(s);
  std::istringstream is(t);
  is.imbue(std::locale::classic());
  double v = 0;
  is >> v;
  return bool(is) && is.peek() == EOF && std::isfinite(v);
}

inline std::uint64_t file_size_of(std::ifstream& in) {
  in.seekg(0, std::ios::end);
  const auto n = in.tellg();
  in.seekg(0, std::ios::beg);
  return n < 0 ? 0 : std::uint64_t(n);
}

/// The file's size and its first n bytes.
inline std::string read_prefix(const std::string& path, std::size_t n, std::uint64_t& file_size) {
  std::ifstream in(path, std::ios::binary);
  c2f::detail::require(bool(in), "cannot read '", path, "': no such file or unreadable");
  file_size = file_size_of(in);
  std::string bytes(std::size_t(std::min<std::uint64_t>(file_size, n)), '\0');
  in.read(bytes.data(), std::streamsize(bytes.size()));
  c2f::detail::require(bool(in) || bytes.empty(), "cannot read '", path, "'");
  return bytes;
}

/// PCL's PCD reader (pcl::PCDReader::readHeader, PCL 1.13) does not stop at the DATA line: it reads on,
/// line by line, skipping empty lines and comments, and takes any line whose first word begins with one of
/// its keys as more header (a second FIELDS, POINTS or DATA, read out of the point data) until a line that
/// begins with none. Refuses a file whose bytes after DATA would be read so, where this header's checks would
/// not hold for what PCL reads (a fuzzer found that: a heap overflow in PCL, then an abort).
inline void check_after_data_line(std::string_view bytes, std::uint64_t offset, std::uint64_t file_size,
                                  std::size_t max_bytes, std::string_view file) {
  static constexpr std::string_view keys[] = {"VERSION", "FIELDS", "COLUMNS",   "SIZE",   "TYPE", "COUNT",
                                              "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
  std::size_t pos = std::size_t(std::min<std::uint64_t>(offset, bytes.size()));
  const std::size_t end = std::min(bytes.size(), pos + max_bytes);
  while (pos < end) {
    std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string_view::npos) eol = bytes.size();
    const std::string_view line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    if (line.empty()) continue;  // PCL skips empty lines
    std::size_t a = 0;           // the first word, as a stream reads it (after any white space)
    while (a < line.size() && std::isspace(static_cast<unsigned char>(line[a]))) ++a;
    std::size_t b = a;
    while (b < line.size() && !std::isspace(static_cast<unsigned char>(line[b]))) ++b;
    const std::string_view word = line.substr(a, b - a);
    if (!word.empty() && word[0] == '#') continue;  // a comment: PCL reads on
    for (std::string_view k : keys)
      c2f::detail::require(word.substr(0, k.size()) != k, "'", file, "': the point data after the DATA line begins ",
                           "with '", k, "', which PCL's reader would take for more header");
    return;  // PCL stops here
  }
  c2f::detail::require(pos >= bytes.size() && bytes.size() >= file_size, "'", file,
                       "': the bytes after the DATA line are empty lines and comments for more than ", max_bytes,
                       " bytes");
}

/// Requires the PCD header's keys in the order of the format's specification (VERSION, FIELDS or COLUMNS, SIZE,
/// TYPE, COUNT, WIDTH, HEIGHT, VIEWPOINT, POINTS, DATA), each at most once. PCL's reader acts on each line as it
/// comes: it allocates POINTS x the point size of the lines read so far and sets the row step at WIDTH, where
/// this check reads the header as a whole. A second POINTS line (a fuzzer's find: 32 GiB for a first
/// "POINTS 2147483644"), or a COUNT or SIZE after POINTS (a buffer smaller than the points PCL writes into it),
/// would let the two disagree. `rank` is the rank of the last key read.
inline void require_in_order(std::size_t& rank, std::string_view key, std::string_view file) {
  static constexpr std::string_view order[] = {"VERSION", "FIELDS", "SIZE",      "TYPE",   "COUNT",
                                               "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
  const std::string_view k = key == "COLUMNS" ? "FIELDS" : key;
  std::size_t r = 0;
  while (r < std::size(order) && order[r] != k) ++r;
  if (r == std::size(order)) return;  // not a key: refused as such by the caller
  c2f::detail::require(r + 1 != rank, "'", file, "': the header has a second ", k, " line");
  if (r + 1 < rank) {  // (the message is built only here: order[rank - 1] needs rank > 0)
    std::string all;
    for (std::string_view o : order) all += (all.empty() ? "" : ", ") + std::string(o);
    c2f::detail::throw_invalid("'", file, "': the header's ", key, " line comes after its ", order[rank - 1],
                               " line (the PCD format's order: ", all, ")");
  }
  rank = r + 1;
}

/// Refuses a header line with control characters (other than tab): readers split lines at different ones.
inline void require_plain_line(std::string_view line, std::string_view file) {
  for (char c : line)
    c2f::detail::require(c == '\t' || (static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7f),
                         "'", file, "': a header line holds a control or non-ASCII character");
}

/// Checks the field lines of a PCD header (FIELDS, SIZE, TYPE, COUNT) and fills h.fields and h.point_step.
inline void check_pcd_fields(PcdHeader& h, const std::vector<std::string_view>& names,
                             const std::vector<std::string_view>& sizes, const std::vector<std::string_view>& types,
                             const std::vector<std::string_view>& counts, std::string_view file) {
  using c2f::detail::require;
  require(!names.empty(), "'", file, "': the PCD header has no FIELDS");
  require(names.size() <= 4096, "'", file, "': ", names.size(), " fields, at most 4096");
  require(sizes.size() == names.size() && types.size() == names.size(), "'", file, "': ", names.size(), " FIELDS but ",
          sizes.size(), " SIZE and ", types.size(), " TYPE entries");
  require(counts.empty() || counts.size() == names.size(), "'", file, "': ", names.size(), " FIELDS but ",
          counts.size(), " COUNT entries");
  for (std::size_t i = 0; i < names.size(); ++i) {
    PcdField f;
    f.name = std::string(names[i]);
    f.size = std::uint32_t(whole_number(sizes[i], 8, file, "SIZE"));
    require(f.size == 1 || f.size == 2 || f.size == 4 || f.size == 8, "'", file, "': field '", f.name, "' has SIZE ",
            f.size, " (1, 2, 4 or 8)");
    require(types[i].size() == 1 && (types[i][0] == 'I' || types[i][0] == 'U' || types[i][0] == 'F'), "'", file,
            "': field '", f.name, "' has TYPE '", types[i], "' (I, U or F)");
    f.type = types[i][0];
    require(f.type != 'F' || f.size == 4 || f.size == 8, "'", file, "': float field '", f.name, "' of SIZE ", f.size);
    f.count = counts.empty() ? 1 : std::uint32_t(whole_number(counts[i], 1u << 20, file, "COUNT"));
    require(f.count >= 1, "'", file, "': field '", f.name, "' has COUNT 0");
    if (f.name != "_")
      for (const auto& g : h.fields) require(g.name != f.name, "'", file, "': field '", f.name, "' appears twice");
    h.point_step += std::uint64_t(f.size) * f.count;
    h.fields.push_back(f);
  }
  require(h.point_step <= (1u << 24), "'", file, "': ", h.point_step, " bytes per point");
  // The fields c2f converts into PCL's point types: PCL maps a field only when its type matches, so a
  // mismatch would silently leave the points at zero.
  auto expect = [&](std::string_view name, const char* types_ok) {
    const std::size_t i = h.find(name);
    if (i == h.fields.size()) return;
    const PcdField& f = h.fields[i];
    require(f.size == 4 && f.count == 1 && std::strchr(types_ok, f.type), "'", file, "': field '", name,
            "' must be one 4-byte value of type ", types_ok, " (it is ", f.count, " x ", f.size, " bytes of ", f.type,
            ")");
  };
  for (const char* n : {"x", "y", "z", "normal_x", "normal_y", "normal_z", "curvature"}) expect(n, "F");
  expect("rgb", "FU");
  expect("rgba", "UF");
  expect("label", "UI");
}

/// Checks the point data a PCD header claims against the file's size (and binary_compressed's sizes after it).
inline void check_pcd_body(const PcdHeader& h, std::string_view bytes, std::uint64_t file_size,
                           const FileLimits& limits, std::string_view file) {
  using c2f::detail::require;
  const std::uint64_t body = file_size > h.data_offset ? file_size - h.data_offset : 0;
  const std::uint64_t decoded = h.points * h.point_step;  // < 2^31 * 2^24
  require(decoded <= limits.max_bytes, "'", file, "': ", h.points, " points of ", h.point_step, " bytes are ", decoded,
          " bytes, over the limit of ", limits.max_bytes, " (FileLimits::max_bytes)");
  if (h.data == "binary") {
    require(body >= decoded, "'", file, "' is truncated: its header claims ", h.points, " points of ", h.point_step,
            " bytes (", decoded, " bytes), the file has ", body, " after the header");
  } else if (h.data == "binary_compressed") {
    require(body >= 8 && bytes.size() >= h.data_offset + 8, "'", file,
            "' is truncated: no compressed sizes after the header");
    std::uint32_t sizes_lzf[2];
    std::memcpy(sizes_lzf, bytes.data() + h.data_offset, 8);
    require(sizes_lzf[0] <= body - 8, "'", file, "' is truncated: ", sizes_lzf[0], " compressed bytes claimed, ",
            body - 8, " in the file");
    require(sizes_lzf[1] == decoded, "'", file, "': ", sizes_lzf[1], " uncompressed bytes claimed, the header's ",
            h.points, " points of ", h.point_step, " bytes are ", decoded);
    // LZF encodes at most 264 bytes in a 3-byte back reference, so no stream expands more than 88-fold.
    require(decoded <= 88 * std::uint64_t(sizes_lzf[0]) + 264, "'", file, "': ", sizes_lzf[0],
            " compressed bytes cannot hold ", decoded, " bytes");
  } else {
    // ascii: every value takes at least one character and a separator
    std::uint64_t values = 0;
    for (const auto& f : h.fields) values += f.count;
    require(h.points <= (body + 1) / (2 * values), "'", file, "' is truncated: its header claims ", h.points,
            " points of ", values, " values, the file has ", body, " bytes after the header");
  }
}
}  // namespace detail

/// Parses and checks a PCD header. `bytes` holds the file's first bytes (at least the header, and for
/// binary_compressed the 8 bytes after it), `file_size` the size of the whole file; `file` names it in errors.
/// @throws c2f::invalid_argument naming the file and what is wrong
inline PcdHeader parse_pcd_header(std::string_view bytes, std::uint64_t file_size, std::string_view file,
                                  const FileLimits& limits = {}) {
  using c2f::detail::require;
  PcdHeader h;
  const auto lines = detail::header_lines(bytes, limits.max_header_bytes, file, "PCD", h.data_offset,
                                          [](std::string_view l) { return l.substr(0, 5) == "DATA "; });
  std::vector<std::string_view> names, sizes, types, counts;
  bool width = false, points = false;
  std::size_t rank = 0;  // of the last key read (detail::require_in_order)
  for (std::string_view line : lines) {
    if (line.empty()) continue;  // as PCL's reader: empty lines are skipped ...
    if (line.back() == '\r') line.remove_suffix(1);
    const auto w = detail::words(line);
    // ... but a line of white space (a lone '\r' included) ends its header, before DATA
    c2f::detail::require(!w.empty(), "'", file, "': a header line of white space only (PCL's reader ends the ",
                         "header there)");
    if (w[0][0] == '#') continue;
    detail::require_plain_line(line, file);
    const std::string_view key = w[0];
    const std::vector<std::string_view> rest(w.begin() + 1, w.end());
    detail::require_in_order(rank, key, file);
    if (key == "VERSION") {
    } else if (key == "FIELDS" || key == "COLUMNS") {
      names = rest;
    } else if (key == "SIZE") {
      sizes = rest;
    } else if (key == "TYPE") {
      types = rest;
    } else if (key == "COUNT") {
      counts = rest;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      require(rest.size() == 1, "'", file, "': ", key, " needs one value");
      const std::uint64_t v = detail::whole_number(rest[0], 0x7fffffff, file, key);
      (key == "WIDTH" ? h.width : key == "HEIGHT" ? h.height : h.points) = v;
      width |= key == "WIDTH";
      points |= key == "POINTS";
    } else if (key == "VIEWPOINT") {
      require(rest.size() == 7 && std::all_of(rest.begin(), rest.end(), detail::finite_number), "'", file,
              "': VIEWPOINT needs 7 finite numbers");
    } else if (key == "DATA") {
      require(rest.size() == 1 && (rest[0] == "ascii" || rest[0] == "binary" || rest[0] == "binary_compressed"), "'",
              file, "': DATA must be ascii, binary or binary_compressed");
      h.data = std::string(rest[0]);
    } else {
      c2f::detail::throw_invalid("'", file, "' is not a PCD file: unknown header line '", line.substr(0, 40), "'");
    }
  }
  detail::check_pcd_fields(h, names, sizes, types, counts, file);
  require(width, "'", file, "': the PCD header has no WIDTH");
  require(h.width * h.height <= 0x7fffffff, "'", file, "': WIDTH x HEIGHT is ", h.width * h.height);
  if (!points) h.points = h.width * h.height;
  require(h.points == h.width * h.height, "'", file, "': POINTS ", h.points, " is not WIDTH x HEIGHT (", h.width, " x ",
          h.height, ")");
  detail::check_pcd_body(h, bytes, file_size, limits, file);
  detail::check_after_data_line(bytes, h.data_offset, file_size, limits.max_header_bytes, file);
  return h;
}

/// Reads the header of the PCD file at `path` and checks it against the file's size.
/// @throws c2f::invalid_argument as parse_pcd_header(), or when the file cannot be read
inline PcdHeader check_pcd(const std::string& path, const FileLimits& limits = {}) {
  std::uint64_t size = 0;
  const std::string bytes = detail::read_prefix(path, limits.max_header_bytes + 16, size);
  return parse_pcd_header(bytes, size, path, limits);
}

namespace detail {

/// Bytes of one value of a PLY scalar type, or 0 for a name PLY does not have.
inline std::size_t ply_type_size(std::string_view t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

/// The fewest bytes one record of the element can take (lists empty).
inline std::uint64_t ply_min_record(const PlyElement& e, bool ascii) {
  std::uint64_t n = 0;
  for (const auto& p : e.properties) n += ascii ? 2 : ply_type_size(p.type);
  return n;
}

}  // namespace detail

/// Parses and checks a PLY header: known format and types, whole-number counts, and the fewest bytes the
/// elements' records can take within the bytes the file has. `file` names the file in errors.
/// @throws c2f::invalid_argument naming the file and what is wrong
inline PlyHeader parse_ply_header(std::string_view bytes, std::uint64_t file_size, std::string_view file,
                                  const FileLimits& limits = {}) {
  using c2f::detail::require;
  require(bytes.substr(0, 4) == "ply\n" || bytes.substr(0, 5) == "ply\r\n", "'", file,
          "' is not a PLY file: it does not start with 'ply'");
  PlyHeader h;
  const auto lines =
      detail::header_lines(bytes, limits.max_header_bytes, file, "PLY", h.data_offset, [](std::string_view l) {
        return detail::words(detail::strip_cr(l)) == std::vector<std::string_view>{"end_header"};
      });
  for (std::size_t i = 1; i + 1 < lines.size(); ++i) {
    const auto w = detail::words(detail::strip_cr(lines[i]));
    if (w.empty() || w[0] == "comment" || w[0] == "obj_info") continue;
    detail::require_plain_line(detail::strip_cr(lines[i]), file);
    if (w[0] == "format") {
      require(w.size() == 3 && (w[1] == "ascii" || w[1] == "binary_little_endian" || w[1] == "binary_big_endian") &&
                  w[2] == "1.0",
              "'", file, "': PLY format line '", lines[i].substr(0, 60),
              "' (ascii, binary_little_endian or binary_big_endian, 1.0)");
      h.format = std::string(w[1]);
    } else if (w[0] == "element") {
      require(w.size() == 3, "'", file, "': bad element line '", lines[i].substr(0, 60), "'");
      require(h.elements.size() < 64, "'", file, "': more than 64 elements");
      PlyElement e;
      e.name = std::string(w[1]);
      e.count = detail::whole_number(w[2], 0xffffffffu, file, "element " + e.name + " count");
      h.elements.push_back(e);
    } else if (w[0] == "property") {
      require(!h.elements.empty(), "'", file, "': a property before any element");
      PlyProperty p;
      p.list = w.size() == 5 && w[1] == "list";
      require(w.size() == (p.list ? 5u : 3u), "'", file, "': bad property line '", lines[i].substr(0, 60), "'");
      p.type = std::string(w[p.list ? 2 : 1]);
      if (p.list) p.item_type = std::string(w[3]);
      p.name = std::string(w.back());
      require(detail::ply_type_size(p.type) > 0 && (!p.list || detail::ply_type_size(p.item_type) > 0), "'", file,
              "': unknown PLY type in '", lines[i].substr(0, 60), "'");
      require(!p.list || p.type.find("int") != std::string::npos || p.type.find("char") != std::string::npos ||
                  p.type.find("short") != std::string::npos,
              "'", file, "': a list counted by ", p.type);
      require(h.elements.back().properties.size() < 4096, "'", file, "': more than 4096 properties");
      h.elements.back().properties.push_back(p);
    } else {
      c2f::detail::throw_invalid("'", file, "': unknown PLY header line '", lines[i].substr(0, 60), "'");
    }
  }
  require(!h.format.empty(), "'", file, "': the PLY header has no format line");
  const bool ascii = h.format == "ascii";
  const std::uint64_t body = file_size > h.data_offset ? file_size - h.data_offset : 0;
  std::uint64_t need = 0;
  for (const auto& e : h.elements) {
    const std::uint64_t rec = detail::ply_min_record(e, ascii);
    require(rec == 0 || e.count <= (body + 1) / rec, "'", file, "' is truncated: element '", e.name, "' claims ",
            e.count, " records of at least ", rec, " bytes, the file has ", body, " after the header");
    need += e.count * rec;
    require(need <= body + 1, "'", file, "' is truncated: its elements need at least ", need, " bytes, the file has ",
            body);
    require(rec > 0 || e.count <= (1u << 20), "'", file, "': element '", e.name, "' has ", e.count,
            " records and no properties");
  }
  return h;
}

/// Reads the header of the PLY file at `path` and checks it against the file's size.
/// @throws c2f::invalid_argument as parse_ply_header(), or when the file cannot be read
inline PlyHeader check_ply(const std::string& path, const FileLimits& limits = {}) {
  std::uint64_t size = 0;
  const std::string bytes = detail::read_prefix(path, limits.max_header_bytes + 16, size);
  return parse_ply_header(bytes, size, path, limits);
}

}  // namespace c2f::io
