// Text mesh formats we read or write ourselves: .off (read and write) and .obj (write, and a
// validating scan before vtkOBJReader reads it).
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"

#include "detail/mesh_io_detail.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace anatomesh::detail {
namespace fs = std::filesystem;

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

/// Splits on blanks.
std::vector<std::string_view> words(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    std::size_t j = i;
    while (j < s.size() && !std::isspace(static_cast<unsigned char>(s[j]))) ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

template <class T> bool parse_number(std::string_view s, T& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

void check_text_line(const fs::path& path, std::string_view line, std::int64_t line_no) {
  for (const char ch : line) {
    const auto c = static_cast<unsigned char>(ch);
    if (c < 0x20 && c != '\t' && c != '\r' && c != '\n' && c != '\f' && c != '\v')
      throw FormatError(quoted(path) + ": binary data on line " + std::to_string(line_no) +
                        " of a text mesh file");
  }
}

std::ifstream open_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open " + quoted(path));
  return in;
}

void append_number(std::string& out, double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, r.ptr);
}

void write_text(const std::string& text, const fs::path& path) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw IoError("cannot create " + quoted(path));
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  out.close();
  if (!out) throw IoError("cannot write " + quoted(path) + " (disk full?)");
}

const std::vector<float>* vertex_normals(const TriMesh& mesh) {
  const auto* a = mesh.vertex_attributes.find("normals");
  if (!a || a->components != 3) return nullptr;
  const auto* v = std::get_if<std::vector<float>>(&a->values);
  return v && v->size() == 3 * mesh.points.size() ? v : nullptr;
}

} // namespace

RawMesh read_off(const fs::path& path) {
  auto in = open_text(path);
  RawMesh raw;
  std::string line;
  std::int64_t line_no = 0;
  // Next non-blank line with '#' comments removed (comments are scanned for the SPACE tag).
  auto next = [&](std::string_view what) -> std::vector<std::string_view> {
    while (std::getline(in, line)) {
      ++line_no;
      check_text_line(path, line, line_no);
      std::string_view s = line;
      if (const auto hash = s.find('#'); hash != std::string_view::npos) {
        if (!raw.declared) raw.declared = find_space_tag(s.substr(hash));
        s = s.substr(0, hash);
      }
      auto w = words(s);
      if (!w.empty()) return w;
    }
    throw FormatError(quoted(path) + ": truncated OFF file (end of file while reading " +
                      std::string(what) + ")");
  };
  auto head = next("the OFF header");
  if (head[0] != "OFF")
    throw FormatError(quoted(path) + ": not an OFF file (first word '" +
                      std::string(head[0].substr(0, 20)) + "', expected 'OFF')");
  head.erase(head.begin());
  if (head.empty()) head = next("the vertex and face counts");
  std::int64_t nv = -1, nf = -1;
  if (head.size() < 2 || !parse_number(head[0], nv) || !parse_number(head[1], nf) || nv < 0 ||
      nf < 0)
    throw FormatError(quoted(path) + ": bad OFF counts line (expected 'vertices faces edges')");
  // Each vertex needs at least 6 bytes ("0 0 0\n"), each face 8: refuse absurd counts early.
  std::error_code ec;
  const auto size = static_cast<std::int64_t>(fs::file_size(path, ec));
  if (nv > std::numeric_limits<std::int32_t>::max() || nf > std::numeric_limits<std::int32_t>::max() ||
      nv * 6 + nf * 8 > size + 16)
    throw FormatError(quoted(path) + ": OFF header declares " + std::to_string(nv) +
                      " vertices and " + std::to_string(nf) + " faces, more than the " +
                      std::to_string(size) + "-byte file can hold (truncated?)");
  raw.mesh.points.reserve(static_cast<std::size_t>(nv));
  for (std::int64_t i = 0; i < nv; ++i) {
    const auto w = next("vertices");
    Vec3d p;
    if (w.size() < 3 || !parse_number(w[0], p.x()) || !parse_number(w[1], p.y()) ||
        !parse_number(w[2], p.z()))
      throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                        ": expected three vertex coordinates");
    raw.mesh.points.push_back(p);
  }
  raw.mesh.triangles.reserve(static_cast<std::size_t>(nf));
  std::vector<std::int32_t> poly;
  for (std::int64_t f = 0; f < nf; ++f) {
    const auto w = next("faces");
    std::int64_t n = 0;
    if (!parse_number(w[0], n) || n < 1 || static_cast<std::int64_t>(w.size()) < 1 + n)
      throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                        ": expected 'n i1 ... in' for a face");
    poly.clear();
    for (std::int64_t k = 1; k <= n; ++k) {
      std::int64_t id = -1;
      if (!parse_number(w[static_cast<std::size_t>(k)], id))
        throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                          ": face index is not an integer");
      if (id < 0 || id >= nv)
        throw TopologyError(quoted(path) + ": line " + std::to_string(line_no) +
                            ": face index " + std::to_string(id) + " outside [0, " +
                            std::to_string(nv - 1) + "]");
      poly.push_back(static_cast<std::int32_t>(id));
    }
    for (std::size_t k = 2; k < poly.size(); ++k)
      raw.mesh.triangles.push_back({poly[0], poly[k - 1], poly[k]});
  }
  return raw;
}

ObjScan scan_obj(const fs::path& path) {
  auto in = open_text(path);
  ObjScan scan;
  std::string line;
  std::int64_t line_no = 0;
  std::int64_t max_positive = 0; // largest 1-based positive index seen
  std::int64_t max_positive_line = 0;
  while (std::getline(in, line)) {
    ++line_no;
    check_text_line(path, line, line_no);
    std::string_view s = trim(line);
    if (s.empty()) continue;
    if (s.front() == '#') {
      if (!scan.declared) scan.declared = find_space_tag(s);
      continue;
    }
    const auto w = words(s);
    const std::string_view key = w[0];
    if (key == "v") {
      double x;
      if (w.size() < 4 || !parse_number(w[1], x) || !parse_number(w[2], x) ||
          !parse_number(w[3], x))
        throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                          ": expected 'v x y z'");
      // VTK's OBJ reader, which reads the file after this scan, would make "nan" or "inf" 0
      for (std::size_t k = 1; k <= 3; ++k)
        if (parse_number(w[k], x) && !std::isfinite(x))
          throw InputError(quoted(path) + ": line " + std::to_string(line_no) +
                           ": vertex coordinate '" + std::string(w[k].substr(0, 20)) +
                           "' is not a finite number");
      ++scan.vertices;
    } else if (key == "vn") {
      double x;
      if (w.size() < 4 || !parse_number(w[1], x) || !parse_number(w[2], x) ||
          !parse_number(w[3], x))
        throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                          ": expected 'vn x y z'");
    } else if (key == "f" || key == "l" || key == "p") {
      if (key == "f") ++scan.faces;
      if (key == "f" && w.size() < 4)
        throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                          ": a face needs at least 3 vertices");
      for (std::size_t k = 1; k < w.size(); ++k) {
        const std::string_view tok = w[k].substr(0, w[k].find('/'));
        std::int64_t id = 0;
        if (!parse_number(tok, id) || id == 0)
          throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                            ": bad vertex index '" + std::string(w[k].substr(0, 20)) + "'");
        if (id < 0) {
          if (-id > scan.vertices)
            throw TopologyError(quoted(path) + ": line " + std::to_string(line_no) +
                                ": relative vertex index " + std::to_string(id) + " before " +
                                std::to_string(scan.vertices) + " vertices");
        } else if (id > max_positive) {
          max_positive = id;
          max_positive_line = line_no;
        }
      }
    } else if (key == "vt" || key == "vp" || key == "g" || key == "o" ||
               key == "s" || key == "usemtl" || key == "mtllib") {
      continue;
    } else {
      throw FormatError(quoted(path) + ": line " + std::to_string(line_no) +
                        ": unknown OBJ statement '" + std::string(key.substr(0, 20)) + "'");
    }
  }
  if (max_positive > scan.vertices)
    throw TopologyError(quoted(path) + ": line " + std::to_string(max_positive_line) +
                        ": vertex index " + std::to_string(max_positive) + " outside [1, " +
                        std::to_string(scan.vertices) + "]");
  if (scan.vertices == 0 && line_no > 0 && scan.faces > 0)
    throw FormatError(quoted(path) + ": faces without vertices");
  return scan;
}

void write_obj(const TriMesh& mesh, const fs::path& path, CoordinateSystem c) {
  std::string out;
  out.reserve(mesh.points.size() * 60 + mesh.triangles.size() * 30 + 128);
  out += "# anatomesh ";
  out += version();
  out += "\n# " + space_tag(c) + "\n";
  for (const auto& p : mesh.points) {
    out += "v ";
    append_number(out, p.x());
    out += ' ';
    append_number(out, p.y());
    out += ' ';
    append_number(out, p.z());
    out += '\n';
  }
  const auto* normals = vertex_normals(mesh);
  if (normals)
    for (std::size_t i = 0; i < mesh.points.size(); ++i) {
      out += "vn";
      for (int k = 0; k < 3; ++k) {
        out += ' ';
        append_number(out, static_cast<double>((*normals)[3 * i + static_cast<std::size_t>(k)]));
      }
      out += '\n';
    }
  for (const auto& f : mesh.triangles) {
    out += 'f';
    for (const auto v : f) {
      const std::string id = std::to_string(static_cast<std::int64_t>(v) + 1);
      out += ' ';
      out += id;
      if (normals) out += "//" + id;
    }
    out += '\n';
  }
  write_text(out, path);
}

void write_off(const TriMesh& mesh, const fs::path& path, CoordinateSystem c) {
  std::string out;
  out.reserve(mesh.points.size() * 60 + mesh.triangles.size() * 30 + 128);
  out += "OFF\n# anatomesh ";
  out += version();
  out += "\n# " + space_tag(c) + "\n";
  out += std::to_string(mesh.points.size()) + " " + std::to_string(mesh.triangles.size()) + " 0\n";
  for (const auto& p : mesh.points) {
    append_number(out, p.x());
    out += ' ';
    append_number(out, p.y());
    out += ' ';
    append_number(out, p.z());
    out += '\n';
  }
  for (const auto& f : mesh.triangles)
    out += "3 " + std::to_string(f[0]) + " " + std::to_string(f[1]) + " " + std::to_string(f[2]) +
           "\n";
  write_text(out, path);
}

void write_ply(const TriMesh& mesh, const fs::path& path, CoordinateSystem c, bool binary) {
  const auto* normals = vertex_normals(mesh);
  std::string out = "ply\nformat ";
  out += binary ? "binary_little_endian" : "ascii";
  out += " 1.0\ncomment anatomesh ";
  out += version();
  out += "\ncomment " + space_tag(c) + "\n";
  out += "element vertex " + std::to_string(mesh.points.size()) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  if (normals) out += "property float nx\nproperty float ny\nproperty float nz\n";
  out += "element face " + std::to_string(mesh.triangles.size()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  static_assert(std::endian::native == std::endian::little, "PLY writer assumes little endian");
  auto put = [&out](const auto& v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof v);
  };
  for (std::size_t i = 0; i < mesh.points.size(); ++i) {
    const Vec3d& p = mesh.points[i];
    if (binary) {
      put(p.x()), put(p.y()), put(p.z());
      if (normals)
        for (int k = 0; k < 3; ++k) put((*normals)[3 * i + static_cast<std::size_t>(k)]);
    } else {
      append_number(out, p.x());
      out += ' ';
      append_number(out, p.y());
      out += ' ';
      append_number(out, p.z());
      if (normals)
        for (int k = 0; k < 3; ++k) {
          out += ' ';
          append_number(out, static_cast<double>((*normals)[3 * i + static_cast<std::size_t>(k)]));
        }
      out += '\n';
    }
  }
  for (const auto& f : mesh.triangles) {
    if (binary) {
      put(std::uint8_t{3});
      put(f[0]), put(f[1]), put(f[2]);
    } else {
      out += "3 " + std::to_string(f[0]) + " " + std::to_string(f[1]) + " " +
             std::to_string(f[2]) + "\n";
    }
  }
  write_text(out, path);
}

} // namespace anatomesh::detail
