// DICOM series: files found by ITK's GDCMSeriesFileNames, each slice read by GDCMImageIO (which
// applies rescale slope/intercept), then sorted and stacked here from the slices'
// ImagePositionPatient / ImageOrientationPatient, with the slice irregularities measured and
// reported rather than ignored.
//
// Choices (documented in image_io.hpp):
//  - a folder with several series: the series with the most files is read (ties: the first ITK
//    lists), and a warning names how many other series were skipped;
//  - slices are sorted by their position along n = row × column (the normal of the first slice);
//    two slices at one position are refused (several volumes in one series);
//  - output: i16 when every slope/intercept is integral and every value fits i16, else f32;
//  - irregular series (unequal steps, gaps, gantry tilt) are refused unless
//    allow_irregular_slices, in which case they are stacked at the mean step along n.

#include "image_io_detail.hpp"

#include "anatomesh/core/error.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

namespace fs = std::filesystem;

namespace anatomesh::detail {
namespace {

std::string quoted(const fs::path& p) {
  std::string s(1, '\'');
  s += p.string();
  s += '\'';
  return s;
}

std::vector<double> parse_numbers(const std::string& s) {
  std::vector<double> out;
  std::string item;
  std::istringstream in(s);
  while (std::getline(in, item, '\\')) {
    try {
      std::size_t used = 0;
      out.push_back(std::stod(item, &used));
    } catch (const std::exception&) {
      return {};
    }
  }
  return out;
}

double tag_number(const RawHeader& h, const char* tag, double fallback) {
  auto it = h.tags.find(tag);
  if (it == h.tags.end()) return fallback;
  const auto v = parse_numbers(it->second);
  return v.empty() ? fallback : v[0];
}

std::string trimmed(const std::string& s) {
  std::size_t b = 0, e = s.size();
  auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\0'; };
  while (b < e && blank(s[b])) ++b;
  while (e > b && blank(s[e - 1])) --e;
  return s.substr(b, e - b);
}

bool is_integral(double v) { return std::isfinite(v) && v == std::nearbyint(v); }

/// Reads one DICOM file; a decoding failure of a compressed file says how to decompress it.
AnyImage read_dicom_file(const fs::path& file, const ImageReadOptions& opt, RawHeader& hdr) {
  try {
    return read_with_itk(file, opt, "GDCMImageIO", &hdr);
  } catch (const FormatError& e) {
    std::ifstream in(file, std::ios::binary);
    std::string head(4096, '\0');
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<std::size_t>(in.gcount()));
    for (const char* ts : {"1.2.840.10008.1.2.4.", "1.2.840.10008.1.2.5"})
      if (head.find(ts) != std::string::npos)
        throw FormatError(std::string(e.what()) +
                          " (the file is compressed, e.g. JPEG 2000, which this GDCM build may not decode:"
                          " decompress it with `gdcmconv --raw IN.dcm OUT.dcm`)");
    throw;
  }
}

/// i16 when the rescale is integral and every value fits, else f32.
AnyImage choose_output(Image<float>&& f, bool integral_rescale) {
  if (integral_rescale) {
    bool fits = true;
    for (const float v : f.buffer())
      if (!(v >= -32768.0f && v <= 32767.0f) || v != std::nearbyint(v)) {
        fits = false;
        break;
      }
    if (fits) return cast_image<std::int16_t>(f);
  }
  return std::move(f);
}

ImageReadResult read_single(const fs::path& file, const ImageReadOptions& opt) {
  RawHeader h;
  AnyImage img = read_dicom_file(file, opt, h);
  ImageReadResult r;
  r.dicom.slices = static_cast<int>(geometry(img).size[2]);
  r.dicom.series_uid = h.tags.count("0020|000e") ? trimmed(h.tags.at("0020|000e")) : "";
  r.dicom.slice_thickness_mm = tag_number(h, "0018|0050", 0);
  r.dicom.rescale_slope = tag_number(h, "0028|1053", 1);
  r.dicom.rescale_intercept = tag_number(h, "0028|1052", 0);
  const bool integral = is_integral(r.dicom.rescale_slope) && is_integral(r.dicom.rescale_intercept);
  r.image = choose_output(to_float(img), integral);
  return r;
}

} // namespace

ImageReadResult read_dicom(const fs::path& path, const ImageReadOptions& opt) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return read_single(path, opt);

  const auto series = itk_dicom_series(path.string());
  if (series.empty()) throw FormatError(quoted(path) + ": no DICOM series found in the folder");
  std::size_t pick = 0;
  for (std::size_t i = 1; i < series.size(); ++i)
    if (series[i].second.size() > series[pick].second.size()) pick = i;
  const auto& [uid, files] = series[pick];
  if (files.empty()) throw FormatError(quoted(path) + ": DICOM series " + uid + " has no files");

  ImageReadResult r;
  DicomSeriesInfo& info = r.dicom;
  info.series_uid = trimmed(uid);
  if (series.size() > 1)
    info.warnings.push_back("the folder holds " + std::to_string(series.size()) +
                            " series; read the largest (" + info.series_uid + ", " +
                            std::to_string(files.size()) + " files) and skipped the others");

  // Pass 1: headers only (geometry, positions, rescale), so that an irregular series is refused
  // before any pixel is read.
  struct Slice {
    Vec3d ipp;
    double along = 0;
    fs::path file;
  };
  std::vector<Slice> slices;
  slices.reserve(files.size());
  Vec3d row = Vec3d::UnitX(), col = Vec3d::UnitY(), normal = Vec3d::UnitZ();
  ImageGeometry first_g;
  bool integral_rescale = true;
  for (std::size_t k = 0; k < files.size(); ++k) {
    const fs::path f = files[k];
    RawHeader h;
    itk_read(f.string(), [&](const RawHeader& hh) -> void* {
      h = hh;
      return nullptr;
    }, true);
    const ImageGeometry g = to_geometry(h.geometry, f);
    if (k == 0) {
      // Memory for the whole stack (f32) before reading the slices.
      ImageGeometry g1 = g;
      g1.size[2] = static_cast<std::int64_t>(files.size());
      check_memory(static_cast<std::uint64_t>(g1.voxel_count()) * 4u, opt, path,
                   size_string(g1) + " DICOM series (f32)");
    }
    if (g.size[2] != 1 || g.size[3] != 1)
      throw FormatError(quoted(f) + ": multi-frame file inside a series (" + size_string(g) +
                        "); read it on its own");
    const auto ipp = parse_numbers(h.tags.count("0020|0032") ? h.tags.at("0020|0032") : "");
    const auto iop = parse_numbers(h.tags.count("0020|0037") ? h.tags.at("0020|0037") : "");
    if (ipp.size() != 3) throw FormatError(quoted(f) + ": no valid ImagePositionPatient (0020,0032)");
    if (iop.size() != 6) throw FormatError(quoted(f) + ": no valid ImageOrientationPatient (0020,0037)");
    const Vec3d r_k(iop[0], iop[1], iop[2]), c_k(iop[3], iop[4], iop[5]);
    if (k == 0) {
      row = r_k.normalized();
      col = c_k.normalized();
      normal = row.cross(col).normalized();
      first_g = g;
      info.slice_thickness_mm = tag_number(h, "0018|0050", 0);
      info.rescale_slope = tag_number(h, "0028|1053", 1);
      info.rescale_intercept = tag_number(h, "0028|1052", 0);
    } else {
      if (g.size[0] != first_g.size[0] || g.size[1] != first_g.size[1])
        throw FormatError(quoted(f) + ": slice size " + size_string(g) + " differs from the series' " +
                          size_string(first_g));
      if ((r_k.normalized() - row).norm() > 1e-4 || (c_k.normalized() - col).norm() > 1e-4)
        throw FormatError(quoted(f) + ": ImageOrientationPatient differs from the first slice's");
      if ((g.spacing.head<2>() - first_g.spacing.head<2>()).cwiseAbs().maxCoeff() > 1e-4)
        throw FormatError(quoted(f) + ": pixel spacing differs from the first slice's");
    }
    integral_rescale = integral_rescale && is_integral(tag_number(h, "0028|1053", 1)) &&
                       is_integral(tag_number(h, "0028|1052", 0));
    Slice s;
    s.ipp = Vec3d(ipp[0], ipp[1], ipp[2]);
    s.along = normal.dot(s.ipp);
    s.file = f;
    slices.push_back(std::move(s));
  }
  std::stable_sort(slices.begin(), slices.end(),
                   [](const Slice& a, const Slice& b) { return a.along < b.along; });
  const int n = static_cast<int>(slices.size());
  info.slices = n;

  // Steps along the normal, and tilt: the stacking direction against the normal.
  std::vector<double> steps;
  for (int k = 1; k < n; ++k) {
    const double step = slices[static_cast<std::size_t>(k)].along - slices[static_cast<std::size_t>(k - 1)].along;
    if (step < 1e-4)
      throw FormatError(quoted(path) + ": slices " + quoted(slices[static_cast<std::size_t>(k - 1)].file.filename()) +
                        " and " + quoted(slices[static_cast<std::size_t>(k)].file.filename()) +
                        " lie at the same position (several volumes in one series?)");
    steps.push_back(step);
  }
  if (!steps.empty()) {
    info.min_step_mm = *std::min_element(steps.begin(), steps.end());
    info.max_step_mm = *std::max_element(steps.begin(), steps.end());
    info.mean_step_mm = (slices.back().along - slices.front().along) / (n - 1);
    std::ostringstream w;
    w.precision(4);
    if (info.max_step_mm - info.min_step_mm > 0.01 * info.mean_step_mm) {
      info.unequal_spacing = true;
      w.str("");
      w << "unequal slice spacing: steps from " << info.min_step_mm << " to " << info.max_step_mm
        << " mm (mean " << info.mean_step_mm << " mm)";
      info.warnings.push_back(w.str());
    }
    if (info.slice_thickness_mm > 0 && info.max_step_mm > 1.01 * info.slice_thickness_mm) {
      info.gaps = true;
      w.str("");
      w << "gaps between slices: steps up to " << info.max_step_mm << " mm exceed the slice thickness of "
        << info.slice_thickness_mm << " mm";
      info.warnings.push_back(w.str());
    }
    const Vec3d span = slices.back().ipp - slices.front().ipp;
    const double off_normal = (span - span.dot(normal) * normal).norm();
    if (off_normal > 1e-3 * std::max(1.0, span.norm())) {
      info.gantry_tilt = true;
      w.str("");
      w << "gantry tilt: slice positions leave the slice normal by "
        << std::atan2(off_normal, std::abs(span.dot(normal))) * 180.0 / M_PI << " degrees";
      info.warnings.push_back(w.str());
    }
  }
  const bool irregular = info.unequal_spacing || info.gaps || info.gantry_tilt;
  if (irregular && !opt.allow_irregular_slices) {
    std::string all;
    for (const auto& w : info.warnings)
      if (w.rfind("the folder holds", 0) != 0) all += (all.empty() ? "" : "; ") + w;
    throw FormatError(quoted(path) + ": irregular DICOM series (" + all +
                      "); refused (allow_irregular_slices stacks it at the mean step)");
  }

  ImageGeometry g;
  g.dimension = 3;
  g.size = {first_g.size[0], first_g.size[1], n, 1};
  g.spacing = {first_g.spacing[0], first_g.spacing[1],
               n > 1 ? info.mean_step_mm : (info.slice_thickness_mm > 0 ? info.slice_thickness_mm : 1.0)};
  g.origin = slices.front().ipp;
  g.direction.col(0) = row;
  g.direction.col(1) = col;
  g.direction.col(2) = normal;
  // Pass 2: the pixels, slice by slice in sorted order.
  Image<float> out(g);
  const std::int64_t per = g.size[0] * g.size[1];
  for (int k = 0; k < n; ++k) {
    RawHeader h;
    const Image<float> px = to_float(read_dicom_file(slices[static_cast<std::size_t>(k)].file, opt, h));
    if (px.count() != per)
      throw FormatError(quoted(slices[static_cast<std::size_t>(k)].file) + ": slice size changed between reads");
    std::copy(px.buffer().begin(), px.buffer().end(), out.data() + k * per);
  }
  slices.clear();
  r.image = choose_output(std::move(out), integral_rescale);
  return r;
}

} // namespace anatomesh::detail
