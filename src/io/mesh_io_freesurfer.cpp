// FreeSurfer surfaces (lh.white, lh.pial, ...), ours: the triangle format (magic FF FF FE,
// big-endian), with the optional volume-info footer that maps its tkr-RAS ("surface RAS")
// coordinates to scanner RAS. See docs/formats.md, "Mesh formats".
#include "anatomesh/core/error.hpp"

#include "detail/mesh_io_detail.hpp"
#include "detail/text_scan.hpp"

#include <Eigen/LU>
#include <cmath>
#include <cstring>
#include <map>
#include <string>

namespace anatomesh::detail {
namespace {

std::uint32_t be32(std::string_view s, std::size_t at) {
  const auto* p = reinterpret_cast<const unsigned char*>(s.data() + at);
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
         std::uint32_t{p[3]};
}
std::int32_t be_i32(std::string_view s, std::size_t at) {
  return static_cast<std::int32_t>(be32(s, at));
}
float be_f32(std::string_view s, std::size_t at) {
  const std::uint32_t u = be32(s, at);
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

/// The volume geometry of the footer ("valid", "volume", "voxelsize", "xras" .. "cras").
struct VolumeInfo {
  bool valid = false;
  bool real_ras = false; ///< head [2, 1, 20]: the points are scanner RAS already
  std::map<std::string, std::vector<double>> fields;
};

/// Parses the footer after the face block; an unknown head or layout gives {} (the footer is
/// dropped, never the surface), a valid one with bad numbers throws naming the field.
VolumeInfo parse_footer(std::string_view f, const std::string& name) {
  VolumeInfo info;
  if (f.size() < 4) return info;
  std::size_t at = 4;
  if (be_i32(f, 0) != 20) {
    if (f.size() < 12 || be_i32(f, 0) != 2 || be_i32(f, 8) != 20) return info;
    const std::int32_t use_real = be_i32(f, 4);
    if (use_real != 0 && use_real != 1) return info;
    info.real_ras = use_real == 1;
    at = 12;
  }
  LineReader lines(f.substr(at));
  std::string_view line;
  while (lines.next(line)) {
    const auto eq = line.find('=');
    if (eq == std::string_view::npos) break; // end of the volume info (other tags may follow)
    const std::string key(trim(line.substr(0, eq)));
    const std::string_view value = trim(line.substr(eq + 1));
    if (key == "valid") {
      info.valid = words(value).size() >= 1 && words(value)[0] == "1";
    } else if (key == "volume" || key == "voxelsize" || key == "xras" || key == "yras" ||
               key == "zras" || key == "cras") {
      const auto w = words(value);
      std::vector<double> v(3);
      if (w.size() != 3 || !parse_number(w[0], v[0]) || !parse_number(w[1], v[1]) ||
          !parse_number(w[2], v[2]) || !std::isfinite(v[0] + v[1] + v[2])) {
        if (info.valid)
          throw FormatError(quoted(name) + ": FreeSurfer volume info '" + key +
                            "' is not three finite numbers");
        continue;
      }
      info.fields[key] = v;
    }
    if (key == "cras") break;
  }
  return info;
}

/// Norig · Torig⁻¹ of the volume geometry: tkr-RAS → scanner RAS.
Mat4d tkr_to_scanner(const VolumeInfo& info, const std::string& name) {
  for (const char* k : {"volume", "voxelsize", "xras", "yras", "zras", "cras"})
    if (!info.fields.count(k))
      throw FormatError(quoted(name) + ": FreeSurfer volume info is marked valid but has no '" + k +
                        "' line");
  const auto& dim = info.fields.at("volume");
  const auto& vs = info.fields.at("voxelsize");
  for (int k = 0; k < 3; ++k)
    if (!(dim[static_cast<std::size_t>(k)] >= 1) || !(vs[static_cast<std::size_t>(k)] > 0))
      throw FormatError(quoted(name) + ": FreeSurfer volume info has volume or voxelsize <= 0");
  Mat3d mdc;
  const char* cols[3] = {"xras", "yras", "zras"};
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r)
      mdc(r, c) = info.fields.at(cols[c])[static_cast<std::size_t>(r)];
  const Vec3d cras(info.fields.at("cras").data());
  const Vec3d size(vs.data()), half(dim[0] / 2, dim[1] / 2, dim[2] / 2);
  const Mat3d m = mdc * size.asDiagonal();
  if (!(std::abs(m.determinant()) > 1e-12))
    throw FormatError(quoted(name) + ": FreeSurfer volume info has singular xras/yras/zras");
  Mat4d norig = Mat4d::Identity(), torig = Mat4d::Identity();
  norig.topLeftCorner<3, 3>() = m;
  norig.topRightCorner<3, 1>() = cras - m * half;
  torig.topLeftCorner<3, 3>() << -vs[0], 0, 0, 0, 0, vs[2], 0, -vs[1], 0;
  torig.topRightCorner<3, 1>() = Vec3d(vs[0] * half[0], -vs[2] * half[2], vs[1] * half[1]);
  return norig * torig.inverse();
}

} // namespace

bool has_freesurfer_magic(std::string_view head) {
  if (head.size() < 3) return false;
  const auto b = [&](std::size_t i) { return static_cast<unsigned char>(head[i]); };
  return b(0) == 0xFF && b(1) == 0xFF && (b(2) == 0xFE || b(2) == 0xFF || b(2) == 0xFD);
}

RawMesh parse_freesurfer_surface(std::string_view bytes, const std::string& name) {
  const std::string q = quoted(name);
  if (!has_freesurfer_magic(bytes))
    throw FormatError(q + ": not a FreeSurfer surface (magic FF FF FE expected)");
  if (static_cast<unsigned char>(bytes[2]) != 0xFE)
    throw FormatError(q + ": FreeSurfer quadrangle surface or curvature file (magic FF FF " +
                      (static_cast<unsigned char>(bytes[2]) == 0xFF ? "FF" : "FD") +
                      "): not supported; convert it to a triangle surface (mris_convert)");
  // "created by ..." line, ended by two newlines (one accepted).
  const auto nl = bytes.find('\n', 3);
  if (nl == std::string_view::npos || nl > 4096)
    throw FormatError(q + ": FreeSurfer surface without the end of its 'created by' line");
  std::size_t at = nl + 1;
  if (at < bytes.size() && bytes[at] == '\n') ++at;
  if (bytes.size() - at < 8)
    throw FormatError(q + ": truncated FreeSurfer surface (no vertex and face counts)");
  const std::int64_t nv = be_i32(bytes, at), nf = be_i32(bytes, at + 4);
  at += 8;
  if (nv < 0 || nf < 0)
    throw FormatError(q + ": FreeSurfer surface with negative counts (" + std::to_string(nv) +
                      " vertices, " + std::to_string(nf) + " faces)");
  const std::uint64_t need =
      12 * static_cast<std::uint64_t>(nv) + 12 * static_cast<std::uint64_t>(nf);
  if (bytes.size() - at < need)
    throw FormatError(q + ": truncated FreeSurfer surface: " + std::to_string(nv) +
                      " vertices and " + std::to_string(nf) + " faces need " +
                      std::to_string(need) + " bytes after the header, the file has " +
                      std::to_string(bytes.size() - at));
  RawMesh raw;
  raw.mesh.points.resize(static_cast<std::size_t>(nv));
  for (std::size_t i = 0; i < raw.mesh.points.size(); ++i, at += 12)
    raw.mesh.points[i] = Vec3d(be_f32(bytes, at), be_f32(bytes, at + 4), be_f32(bytes, at + 8));
  raw.mesh.triangles.reserve(static_cast<std::size_t>(nf));
  std::vector<std::int32_t> tri(3);
  for (std::int64_t f = 0; f < nf; ++f, at += 12) {
    for (std::size_t k = 0; k < 3; ++k) {
      tri[k] = be_i32(bytes, at + 4 * k);
      if (tri[k] < 0 || tri[k] >= nv)
        throw TopologyError(q + ": FreeSurfer face " + std::to_string(f) + " has vertex index " +
                            std::to_string(tri[k]) + " outside [0, " + std::to_string(nv - 1) +
                            "]");
    }
    add_polygon(raw.mesh, tri);
  }
  const VolumeInfo info = parse_footer(bytes.substr(at), name);
  raw.declared = CoordinateSystem::RAS;
  if (info.real_ras) {
    raw.source_space = "FreeSurfer scanner RAS (the file says useRealRAS = 1)";
  } else if (info.valid) {
    const Mat4d t = tkr_to_scanner(info, name);
    for (auto& p : raw.mesh.points)
      p = t.topLeftCorner<3, 3>() * p + t.topRightCorner<3, 1>();
    const auto& c = info.fields.at("cras");
    raw.source_space = "FreeSurfer scanner RAS (tkr-RAS mapped by the file's volume info, c_ras " +
                       error_number(c[0]) + "," + error_number(c[1]) + "," + error_number(c[2]) +
                       ")";
  } else {
    raw.source_space = "FreeSurfer tkr-RAS (surface RAS: the file has no valid volume info, "
                       "scanner RAS unknown)";
  }
  return raw;
}

} // namespace anatomesh::detail
