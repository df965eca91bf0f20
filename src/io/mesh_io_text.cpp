// Text mesh formats we parse ourselves: .off (read and write) and Wavefront .obj (read and
// write). The parsers work on bytes in memory (see detail/mesh_io_detail.hpp).
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"

#include "detail/mesh_io_detail.hpp"
#include "detail/text_scan.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace anatomesh::detail {
namespace fs = std::filesystem;

std::size_t add_polygon(TriMesh& mesh, const std::vector<std::int32_t>& poly) {
  std::size_t added = 0;
  for (std::size_t k = 2; k < poly.size(); ++k) {
    const std::int32_t a = poly[0], b = poly[k - 1], c = poly[k];
    if (a == b || b == c || a == c) continue;
    mesh.triangles.push_back({a, b, c});
    ++added;
  }
  return added;
}

namespace {

std::string at_line(const std::string& name, std::int64_t line_no) {
  return quoted(name) + ": line " + std::to_string(line_no) + ": ";
}

std::string clip(std::string_view s) { return std::string(s.substr(0, 20)); }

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

/// Three finite coordinates from words 1..3 (InputError for NaN/Inf, FormatError otherwise).
Vec3d parse_point(const std::vector<std::string_view>& w, std::size_t first, const std::string& where,
                  const char* expected) {
  Vec3d p;
  if (w.size() < first + 3) throw FormatError(where + "expected '" + expected + "'");
  for (std::size_t k = 0; k < 3; ++k) {
    if (!parse_number(w[first + k], p[static_cast<Eigen::Index>(k)]))
      throw FormatError(where + "expected '" + expected + "', found '" + clip(w[first + k]) + "'");
    if (!std::isfinite(p[static_cast<Eigen::Index>(k)]))
      throw InputError(where + "coordinate '" + clip(w[first + k]) + "' is not a finite number");
  }
  return p;
}

} // namespace

RawMesh parse_off(std::string_view bytes, const std::string& name) {
  LineReader lines(bytes);
  RawMesh raw;
  // Next non-blank line with '#' comments removed (comments are scanned for the SPACE tag).
  auto next = [&](std::string_view what) -> std::vector<std::string_view> {
    std::string_view s;
    while (lines.next(s)) {
      if (has_binary(s))
        throw FormatError(quoted(name) + ": binary data on line " +
                          std::to_string(lines.line_no()) + " of a text mesh file");
      if (const auto hash = s.find('#'); hash != std::string_view::npos) {
        if (!raw.declared) raw.declared = find_space_tag(s.substr(hash));
        s = s.substr(0, hash);
      }
      auto w = words(s);
      if (!w.empty()) return w;
    }
    throw FormatError(quoted(name) + ": truncated OFF file (end of file while reading " +
                      std::string(what) + ")");
  };
  auto head = next("the OFF header");
  if (head[0] != "OFF")
    throw FormatError(quoted(name) + ": not an OFF file (first word '" + clip(head[0]) +
                      "', expected 'OFF')");
  head.erase(head.begin());
  if (head.empty()) head = next("the vertex and face counts");
  std::int64_t nv = -1, nf = -1;
  if (head.size() < 2 || !parse_number(head[0], nv) || !parse_number(head[1], nf) || nv < 0 ||
      nf < 0)
    throw FormatError(quoted(name) + ": line " + std::to_string(lines.line_no()) +
                      ": bad OFF counts line (expected 'vertices faces edges')");
  // Each vertex needs at least 6 bytes ("0 0 0\n"), each face 8: refuse absurd counts early.
  const auto size = static_cast<std::int64_t>(bytes.size());
  if (nv > kMaxMeshElements || nf > kMaxMeshElements || nv * 6 + nf * 8 > size + 16)
    throw FormatError(quoted(name) + ": OFF header declares " + std::to_string(nv) +
                      " vertices and " + std::to_string(nf) + " faces, more than the " +
                      std::to_string(size) + "-byte file can hold (truncated?)");
  raw.mesh.points.reserve(static_cast<std::size_t>(nv));
  for (std::int64_t i = 0; i < nv; ++i) {
    const auto w = next("vertices");
    raw.mesh.points.push_back(parse_point(w, 0, at_line(name, lines.line_no()), "x y z"));
  }
  raw.mesh.triangles.reserve(static_cast<std::size_t>(nf));
  std::vector<std::int32_t> poly;
  for (std::int64_t f = 0; f < nf; ++f) {
    const auto w = next("faces");
    std::int64_t n = 0;
    if (!parse_number(w[0], n) || n < 1 || static_cast<std::int64_t>(w.size()) < 1 + n)
      throw FormatError(at_line(name, lines.line_no()) + "expected 'n i1 ... in' for a face");
    poly.clear();
    for (std::int64_t k = 1; k <= n; ++k) {
      std::int64_t id = -1;
      if (!parse_number(w[static_cast<std::size_t>(k)], id))
        throw FormatError(at_line(name, lines.line_no()) + "face index is not an integer");
      if (id < 0 || id >= nv)
        throw TopologyError(at_line(name, lines.line_no()) + "face index " + std::to_string(id) +
                            " outside [0, " + std::to_string(nv - 1) + "]");
      poly.push_back(static_cast<std::int32_t>(id));
    }
    add_polygon(raw.mesh, poly);
  }
  return raw;
}

namespace {

/// One corner of an OBJ face: 0-based vertex, texture and normal indices (−1: none).
struct ObjCorner {
  std::int64_t v = -1, t = -1, n = -1;
};

/// Parses "v", "v/t", "v//n" or "v/t/n"; negative indices are relative to the counts so far.
ObjCorner parse_corner(std::string_view tok, std::int64_t nv, std::int64_t nt, std::int64_t nn,
                       const std::string& where) {
  std::string_view part[3];
  int parts = 0;
  for (std::size_t b = 0; parts < 3;) {
    const auto e = tok.find('/', b);
    part[parts++] = tok.substr(b, e == std::string_view::npos ? std::string_view::npos : e - b);
    if (e == std::string_view::npos) break;
    b = e + 1;
    if (parts == 3) throw FormatError(where + "bad vertex reference '" + clip(tok) + "'");
  }
  auto index = [&](std::string_view s, std::int64_t count, const char* what) -> std::int64_t {
    std::int64_t id = 0;
    if (!parse_number(s, id) || id == 0)
      throw FormatError(where + "bad " + what + " index '" + clip(tok) + "'");
    if (id > 0) return id - 1; // checked against the final count at the end
    if (-id > count) {
      const std::string msg = where + "relative " + what + " index " + std::to_string(id) +
                              " before " + std::to_string(count) + " " + what + "s";
      if (std::string_view(what) == "vertex") throw TopologyError(msg);
      throw FormatError(msg);
    }
    return count + id;
  };
  ObjCorner c;
  c.v = index(part[0], nv, "vertex");
  if (parts >= 2 && !part[1].empty()) c.t = index(part[1], nt, "texture");
  if (parts == 3) c.n = index(part[2], nn, "normal");
  if (parts == 2 && part[1].empty()) throw FormatError(where + "bad vertex reference '" + clip(tok) + "'");
  return c;
}

/// Per-vertex normals when every corner names one and each vertex always the same one.
void obj_normals(TriMesh& mesh, const std::vector<ObjCorner>& corners,
                 const std::vector<float>& vn) {
  if (vn.empty() || corners.empty()) return;
  std::vector<std::int64_t> of(mesh.points.size(), -1);
  for (const auto& c : corners) {
    auto& slot = of[static_cast<std::size_t>(c.v)];
    if (c.n < 0 || (slot >= 0 && slot != c.n)) return;
    slot = c.n;
  }
  auto& out = mesh.vertex_attributes.add<float>("normals", 3, mesh.points.size());
  for (std::size_t i = 0; i < of.size(); ++i)
    if (of[i] >= 0)
      for (std::size_t k = 0; k < 3; ++k)
        out[3 * i + k] = vn[3 * static_cast<std::size_t>(of[i]) + k];
}

} // namespace

RawMesh parse_obj(std::string_view bytes, const std::string& name) {
  RawMesh raw;
  LineReader lines(bytes);
  std::vector<float> vn;
  std::int64_t nt = 0;
  std::vector<ObjCorner> corners;     // of all faces
  std::vector<std::size_t> face_end;  // corner count after each face
  std::vector<std::int64_t> face_line;
  std::string_view line;
  while (lines.next(line)) {
    const std::string where = at_line(name, lines.line_no());
    if (has_binary(line))
      throw FormatError(quoted(name) + ": binary data on line " + std::to_string(lines.line_no()) +
                        " of a text mesh file");
    const std::string_view s = trim(line);
    if (s.empty()) continue;
    if (s.front() == '#') {
      if (!raw.declared) raw.declared = find_space_tag(s);
      continue;
    }
    const auto w = words(s);
    const std::string_view key = w[0];
    const auto nv = static_cast<std::int64_t>(raw.mesh.points.size());
    if (key == "v") {
      if (w.size() > 8) throw FormatError(where + "expected 'v x y z [w]' or 'v x y z r g b'");
      raw.mesh.points.push_back(parse_point(w, 1, where, "v x y z"));
      double extra = 0;
      for (std::size_t k = 4; k < w.size(); ++k)
        if (!parse_number(w[k], extra)) throw FormatError(where + "'" + clip(w[k]) + "' is not a number");
      if (raw.mesh.points.size() > static_cast<std::size_t>(kMaxMeshElements))
        throw FormatError(where + "more than 2^31 - 1 vertices");
    } else if (key == "vn") {
      const Vec3d n = parse_point(w, 1, where, "vn x y z");
      for (int k = 0; k < 3; ++k) vn.push_back(static_cast<float>(n[k]));
    } else if (key == "vt") {
      double x = 0;
      if (w.size() < 2 || w.size() > 4) throw FormatError(where + "expected 'vt u [v [w]]'");
      for (std::size_t k = 1; k < w.size(); ++k)
        if (!parse_number(w[k], x)) throw FormatError(where + "'" + clip(w[k]) + "' is not a number");
      ++nt;
    } else if (key == "f" || key == "l" || key == "p") {
      if (key == "f" && w.size() < 4) throw FormatError(where + "a face needs at least 3 vertices");
      if (w.size() < 2) throw FormatError(where + "'" + std::string(key) + "' without vertices");
      const auto nn = static_cast<std::int64_t>(vn.size() / 3);
      for (std::size_t k = 1; k < w.size(); ++k) {
        const ObjCorner c = parse_corner(w[k], nv, nt, nn, where);
        if (key != "f") continue; // lines and points: checked, dropped
        corners.push_back(c);
      }
      if (key == "f") {
        face_end.push_back(corners.size());
        face_line.push_back(lines.line_no());
      }
    } else if (key == "vp" || key == "g" || key == "o" || key == "s" || key == "usemtl" ||
               key == "mtllib") {
      continue;
    } else {
      throw FormatError(where + "unknown OBJ statement '" + clip(key) + "'");
    }
  }
  const auto nv = static_cast<std::int64_t>(raw.mesh.points.size());
  const auto nn = static_cast<std::int64_t>(vn.size() / 3);
  if (nv == 0 && !face_end.empty()) throw FormatError(quoted(name) + ": faces without vertices");
  std::vector<std::int32_t> poly;
  std::size_t begin = 0;
  for (std::size_t f = 0; f < face_end.size(); ++f) {
    poly.clear();
    const std::string where = at_line(name, face_line[f]);
    for (std::size_t k = begin; k < face_end[f]; ++k) {
      const ObjCorner& c = corners[k];
      if (c.v >= nv)
        throw TopologyError(where + "vertex index " + std::to_string(c.v + 1) + " outside [1, " +
                            std::to_string(nv) + "]");
      if (c.t >= nt)
        throw FormatError(where + "texture index " + std::to_string(c.t + 1) + " but the file has " +
                          std::to_string(nt) + " 'vt' lines");
      if (c.n >= nn)
        throw FormatError(where + "normal index " + std::to_string(c.n + 1) + " but the file has " +
                          std::to_string(nn) + " 'vn' lines");
      poly.push_back(static_cast<std::int32_t>(c.v));
    }
    begin = face_end[f];
    add_polygon(raw.mesh, poly);
  }
  obj_normals(raw.mesh, corners, vn);
  return raw;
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
  if (binary) // the exact size: one allocation, not a doubling string
    out.reserve(out.size() + mesh.points.size() * (3 * sizeof(double) + (normals ? 3 * sizeof(float) : 0)) +
                mesh.triangles.size() * (1 + 3 * sizeof(std::int32_t)));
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
