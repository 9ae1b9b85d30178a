#include "model_files.hpp"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "c2f/core/error.hpp"

namespace c2f::workflow {

// to FILE.tmp, flushed and closed, then renamed onto FILE; on any failure the temporary is removed
static void write_atomically(const std::string& file, const std::string& data, std::ios::openmode mode) {
  const std::string tmp = file + ".tmp";
  bool ok = false;
  {
    std::ofstream out(tmp, mode | std::ios::trunc);
    if (out) {
      out.write(data.data(), std::streamsize(data.size()));
      out.flush();
      out.close();
      ok = !out.fail();
    }
  }
  std::error_code ec;
  if (ok) std::filesystem::rename(tmp, file, ec);
  if (!ok || ec) {
    std::filesystem::remove(tmp, ec);
    detail::throw_invalid("cannot write '", file, "' (no such folder, no permission, or disk full)");
  }
}

void write_model_pcd(const std::string& file, const std::vector<LabelledSurface>& surfaces) {
  std::size_t n = 0;
  for (const auto& s : surfaces) {
    detail::require(
        s.normals.cols() == s.points.cols() && (s.rgb.empty() || s.rgb.size() == std::size_t(s.points.cols())),
        "write_model_pcd: surface ", s.label, " has mismatched sizes");
    n += std::size_t(s.points.cols());
  }
  std::ostringstream h;
  h << "# .PCD v0.7 - c2f build-model: one surface (label) per view, model frame\n"
    << "VERSION 0.7\nFIELDS x y z rgb normal_x normal_y normal_z label\nSIZE 4 4 4 4 4 4 4 4\n"
    << "TYPE F F F U F F F U\nCOUNT 1 1 1 1 1 1 1 1\nWIDTH " << n << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << n
    << "\nDATA binary\n";
  std::string data = h.str();
  const std::size_t header = data.size();
  data.resize(header + n * 32);
  char* p = &data[header];
  for (const auto& s : surfaces)
    for (Eigen::Index i = 0; i < s.points.cols(); ++i) {
      float xyz[3] = {s.points(0, i), s.points(1, i), s.points(2, i)};
      float nrm[3] = {s.normals(0, i), s.normals(1, i), s.normals(2, i)};
      std::uint32_t rgb = 0x808080;
      if (!s.rgb.empty()) {
        const auto& c = s.rgb[std::size_t(i)];
        rgb = (std::uint32_t(c[0]) << 16) | (std::uint32_t(c[1]) << 8) | std::uint32_t(c[2]);
      }
      std::memcpy(p, xyz, 12);
      std::memcpy(p + 12, &rgb, 4);
      std::memcpy(p + 16, nrm, 12);
      std::memcpy(p + 28, &s.label, 4);
      p += 32;
    }
  write_atomically(file, data, std::ios::binary);
}

void write_trajectory(const std::string& file, const std::vector<std::size_t>& ids,
                      const std::vector<Eigen::Matrix4d>& poses) {
  detail::require(ids.size() == poses.size(), "write_trajectory: ", ids.size(), " ids for ", poses.size(), " poses");
  std::ostringstream o;
  char buf[256];
  for (std::size_t k = 0; k < poses.size(); ++k) {
    o << ids[k] << ' ' << ids[k] << ' ' << ids[k] + 1 << '\n';
    for (int r = 0; r < 4; ++r) {
      std::snprintf(buf, sizeof buf, "%.17g %.17g %.17g %.17g\n", poses[k](r, 0), poses[k](r, 1), poses[k](r, 2),
                    poses[k](r, 3));
      o << buf;
    }
  }
  write_atomically(file, o.str(), std::ios::out);
}

void read_trajectory(const std::string& file, std::vector<std::size_t>& ids, std::vector<Eigen::Matrix4d>& poses) {
  std::ifstream in(file);
  detail::require(bool(in), "cannot read trajectory '", file, "': no such file or unreadable");
  ids.clear();
  poses.clear();
  std::string line;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::istringstream hs(line);
    long long a = 0, b = 0, c = 0;
    detail::require(bool(hs >> a >> b >> c) && a >= 0, "trajectory '", file, "': expected a line 'id id id+1', got '",
                    line, "'");
    Eigen::Matrix4d T;
    for (int i = 0; i < 16; ++i) {
      in >> T(i / 4, i % 4);
      detail::require(bool(in), "trajectory '", file, "': pose ", poses.size(), " is cut short");
    }
    std::getline(in, line);  // rest of the last row
    detail::require(T.allFinite(), "trajectory '", file, "': pose ", poses.size(), " is NaN or infinite");
    ids.push_back(std::size_t(a));
    poses.push_back(T);
  }
  detail::require(!poses.empty(), "trajectory '", file, "' holds no pose");
}

}  // namespace c2f::workflow
