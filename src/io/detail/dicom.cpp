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
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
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

// ---------------------------------------------------------------- our own pass over a file

/// What check_dicom_file found at the top level of a file's data set.
struct DicomFacts {
  std::string transfer_syntax;
  std::int64_t rows = -1, columns = -1, bits_allocated = -1, samples = 1, frames = 1; ///< -1: absent
  std::int64_t bits_stored = -1, high_bit = -1, pixel_representation = -1, planar = -1;
  std::string photometric;
  bool frames_given = false, frame_increment = false; ///< (0028,0008), (0028,0009) present
  std::vector<double> pixel_spacing, orientation, position;
  bool has_pixel_data = false;
};

/// A minimal reader of the DICOM element structure (PS3.5 §7): tags, VRs, lengths, sequences
/// and items of defined or undefined length, encapsulated pixel data. It proves that every
/// element lies inside the file and that uncompressed pixel data hold what Rows, Columns,
/// BitsAllocated, SamplesPerPixel and NumberOfFrames promise, before GDCM (which asserts on a
/// short file) decodes anything.
class DicomScanner {
public:
  DicomScanner(const fs::path& file, std::uint64_t size) : in_(file, std::ios::binary), file_(file), size_(size) {}

  DicomFacts scan() {
    char pre[132] = {};
    in_.read(pre, sizeof pre);
    // Files without the Part 10 preamble (old ACR-NEMA style) are left to GDCM: their encoding
    // can only be guessed.
    if (in_.gcount() != 132 || std::memcmp(pre + 128, "DICM", 4) != 0) return facts_;
    in_.clear();
    std::uint64_t pos = 132;
    // File meta group (0002): explicit VR little endian.
    if (size_ - pos < 8) fail("nothing but " + std::to_string(size_ - pos) + " bytes after the DICM magic");
    while (pos + 8 <= size_) {
      if (u16_at(pos, false) != 0x0002) break;
      pos = element(pos, 0, true);
    }
    if (pos == 132) fail("no file meta group (0002,xxxx) after the DICM magic");
    if (pos >= size_) fail("truncated: no data set after the file meta group");
    const std::string& ts = facts_.transfer_syntax;
    if (ts == "1.2.840.10008.1.2.1.99") return facts_; // deflated data set: GDCM's to read
    big_ = ts == "1.2.840.10008.1.2.2";
    if (ts.empty() && pos + 2 <= size_ && u16_at(pos, false) > 0xff && u16_at(pos, true) <= 0xff) big_ = true;
    explicit_ = looks_explicit(pos); // as GDCM does: some files contradict their transfer syntax
    encapsulated_ = !ts.empty() && ts != "1.2.840.10008.1.2" && ts != "1.2.840.10008.1.2.1" &&
                    ts != "1.2.840.10008.1.2.2";
    while (pos < size_ && !facts_.has_pixel_data) {
      if (size_ - pos < 8) fail("truncated: " + std::to_string(size_ - pos) + " stray bytes at the end");
      pos = element(pos, 0, false);
    }
    return facts_;
  }

private:
  [[noreturn]] void fail(const std::string& why) const {
    throw FormatError(quoted(file_) + ": corrupt DICOM file: " + why);
  }
  std::string bytes_at(std::uint64_t pos, std::uint64_t n) {
    if (pos + n > size_) fail("truncated at byte " + std::to_string(pos));
    std::string b(static_cast<std::size_t>(n), '\0');
    in_.seekg(static_cast<std::streamoff>(pos));
    in_.read(b.data(), static_cast<std::streamsize>(n));
    if (static_cast<std::uint64_t>(in_.gcount()) != n) fail("unreadable at byte " + std::to_string(pos));
    return b;
  }
  std::uint32_t u16_at(std::uint64_t pos, bool big) {
    const std::string b = bytes_at(pos, 2);
    const auto x = static_cast<unsigned char>(b[0]), y = static_cast<unsigned char>(b[1]);
    return big ? (x << 8 | y) : (y << 8 | x);
  }
  std::uint32_t u32_at(std::uint64_t pos, bool big) {
    const std::string b = bytes_at(pos, 4);
    std::uint32_t v = 0;
    for (int k = 0; k < 4; ++k)
      v |= std::uint32_t{static_cast<unsigned char>(b[static_cast<std::size_t>(big ? 3 - k : k)])} << (8 * k);
    return v;
  }
  bool looks_explicit(std::uint64_t pos) {
    if (pos + 6 > size_) return true;
    const std::string vr = bytes_at(pos + 4, 2);
    return std::isupper(static_cast<unsigned char>(vr[0])) && std::isupper(static_cast<unsigned char>(vr[1]));
  }
  static bool known_vr(const std::string& vr) {
    static const char* vrs[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FL", "FD", "IS", "LO", "LT",
                                "OB", "OD", "OF", "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST",
                                "SV", "TM", "UC", "UI", "UL", "UN", "UR", "US", "UT", "UV"};
    for (const char* v : vrs)
      if (vr == v) return true;
    return false;
  }
  static std::string printable(const std::string& s) {
    std::string o;
    for (const char c : s) o += (c >= 32 && c < 127) ? c : '?';
    return o;
  }
  static std::string tag_name(std::uint32_t g, std::uint32_t e) {
    char b[16];
    std::snprintf(b, sizeof b, "(%04X,%04X)", g, e);
    return b;
  }

  /// One element at `pos` (meta: explicit little endian); returns the position after it.
  std::uint64_t element(std::uint64_t pos, int depth, bool meta) {
    if (depth > 32) fail("sequences nested more than 32 deep");
    const bool big = meta ? false : big_, expl = meta ? true : explicit_;
    const std::uint32_t g = u16_at(pos, big), e = u16_at(pos + 2, big);
    std::uint64_t len = 0, value = 0;
    std::string vr;
    if (g == 0xFFFE) { // item tags are always tag + 4-byte length
      len = u32_at(pos + 4, big);
      value = pos + 8;
    } else if (expl) {
      vr = bytes_at(pos + 4, 2);
      if (!known_vr(vr))
        fail("element " + tag_name(g, e) + " at byte " + std::to_string(pos) + " has the invalid VR '" +
             printable(vr) + "'");
      static const char* long_vrs[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
      bool long_form = false;
      for (const char* l : long_vrs) long_form = long_form || vr == l;
      if (long_form) {
        len = u32_at(pos + 8, big);
        value = pos + 12;
      } else {
        len = u16_at(pos + 6, big);
        value = pos + 8;
      }
    } else {
      len = u32_at(pos + 4, big);
      value = pos + 8;
    }
    const bool pixel = depth == 0 && g == 0x7FE0 && e == 0x0010;
    if (depth == 0 && !meta && g != 0xFFFE) { // PS3.5 §7.1: ascending tag order
      const std::uint32_t tag = g << 16 | e;
      if (last_tag_ != 0 && tag <= last_tag_)
        fail("element " + tag_name(g, e) + " at byte " + std::to_string(pos) + " is out of order (after " +
             tag_name(last_tag_ >> 16, last_tag_ & 0xFFFF) + ")");
      last_tag_ = tag;
    }
    if (g == 0xFFFE && depth == 0) fail("item tag " + tag_name(g, e) + " outside a sequence at byte " + std::to_string(pos));
    if (len == 0xFFFFFFFFu) {
      if (pixel && !encapsulated_) fail("uncompressed pixel data of undefined length");
      const std::uint64_t end = undefined_length(value, depth, vr == "UN" || (!expl && !pixel));
      if (pixel) pixel_checks(0, true);
      return end;
    }
    if (value + len > size_)
      fail("truncated: element " + tag_name(g, e) + " at byte " + std::to_string(pos) + " claims " +
           std::to_string(len) + " bytes, " + std::to_string(size_ - std::min(size_, value)) + " remain");
    if (depth == 0 || meta) record(g, e, value, len, big);
    if (pixel) pixel_checks(len, false);
    return value + len;
  }

  /// A sequence or encapsulated pixel data of undefined length: items up to the delimiter.
  std::uint64_t undefined_length(std::uint64_t pos, int depth, bool implicit_inside) {
    const bool keep = explicit_;
    if (implicit_inside) explicit_ = false; // UN of undefined length holds implicit VR items
    while (true) {
      if (pos + 8 > size_) fail("truncated: a sequence or pixel data item list has no end");
      const std::uint32_t g = u16_at(pos, big_), e = u16_at(pos + 2, big_);
      const std::uint32_t len = u32_at(pos + 4, big_);
      if (g != 0xFFFE) fail("expected an item at byte " + std::to_string(pos) + ", found " + tag_name(g, e));
      pos += 8;
      if (e == 0xE0DD) break; // sequence delimiter
      if (e != 0xE000) fail("unexpected " + tag_name(g, e) + " at byte " + std::to_string(pos - 8));
      if (len != 0xFFFFFFFFu) {
        if (pos + len > size_)
          fail("truncated: an item at byte " + std::to_string(pos - 8) + " claims " + std::to_string(len) +
               " bytes, " + std::to_string(size_ - pos) + " remain");
        pos += len;
        continue;
      }
      while (true) { // item of undefined length: elements up to the item delimiter
        if (pos + 8 > size_) fail("truncated: an item has no end");
        if (u16_at(pos, big_) == 0xFFFE && u16_at(pos + 2, big_) == 0xE00D) {
          pos += 8;
          break;
        }
        pos = element(pos, depth + 1, false);
      }
    }
    explicit_ = keep;
    return pos;
  }

  void record(std::uint32_t g, std::uint32_t e, std::uint64_t value, std::uint64_t len, bool big) {
    const auto text = [&] { return len <= 1024 ? trimmed(bytes_at(value, len)) : std::string(); };
    const auto us = [&]() -> std::int64_t {
      if (len != 2) fail(tag_name(g, e) + " has a value of " + std::to_string(len) + " bytes (an US of 2 bytes)");
      return u16_at(value, big);
    };
    const std::uint32_t tag = g << 16 | e;
    switch (tag) {
    case 0x00020010: facts_.transfer_syntax = text(); break;
    case 0x00280010: facts_.rows = us(); break;
    case 0x00280011: facts_.columns = us(); break;
    case 0x00280100: facts_.bits_allocated = us(); break;
    case 0x00280002: facts_.samples = us(); break;
    case 0x00280006: facts_.planar = us(); break;
    case 0x00280101: facts_.bits_stored = us(); break;
    case 0x00280102: facts_.high_bit = us(); break;
    case 0x00280103: facts_.pixel_representation = us(); break;
    case 0x00280004: facts_.photometric = text(); break;
    case 0x00280009: facts_.frame_increment = true; break;
    case 0x00280008: {
      facts_.frames_given = true;
      const auto v = parse_numbers(text());
      facts_.frames = v.size() == 1 && v[0] >= 1 && v[0] < 1e9 ? static_cast<std::int64_t>(v[0]) : -1;
      if (facts_.frames < 0) fail("NumberOfFrames (0028,0008) = '" + text() + "'");
      break;
    }
    case 0x00280030: facts_.pixel_spacing = parse_numbers(text()); if (facts_.pixel_spacing.empty()) facts_.pixel_spacing = {std::nan("")}; break;
    case 0x00200037: facts_.orientation = parse_numbers(text()); if (facts_.orientation.empty()) facts_.orientation = {std::nan("")}; break;
    case 0x00200032: facts_.position = parse_numbers(text()); if (facts_.position.empty()) facts_.position = {std::nan("")}; break;
    default: break;
    }
  }

public:
  /// The image pixel module fields that GDCM asserts on (PixelFormat, RAWCodec), when present.
  void check_fields() const {
    const DicomFacts& f = facts_;
    const auto bad = [&](const char* field, std::int64_t v, const std::string& rule) {
      fail(std::string(field) + " = " + std::to_string(v) + " (" + rule + ")");
    };
    if (f.rows == 0) bad("Rows (0028,0010)", f.rows, "at least 1");
    if (f.columns == 0) bad("Columns (0028,0011)", f.columns, "at least 1");
    if (f.samples != 1 && f.samples != 3) bad("SamplesPerPixel (0028,0002)", f.samples, "1 or 3");
    if (f.planar > 1) bad("PlanarConfiguration (0028,0006)", f.planar, "0 or 1");
    const std::int64_t ba = f.bits_allocated;
    if (ba != -1 && ba != 1 && ba != 8 && ba != 16 && ba != 32 && ba != 64) // 1: binary segmentations
      bad("BitsAllocated (0028,0100)", ba, "1, 8, 16, 32 or 64");
    const std::int64_t cap = ba > 0 ? ba : 64;
    if (f.bits_stored == 0 || f.bits_stored > cap)
      bad("BitsStored (0028,0101)", f.bits_stored, "1 to BitsAllocated = " + std::to_string(cap));
    if (f.high_bit >= cap) bad("HighBit (0028,0102)", f.high_bit, "below BitsAllocated = " + std::to_string(cap));
    if (f.high_bit >= 0 && f.bits_stored > 0 && f.high_bit + 1 < f.bits_stored)
      bad("HighBit (0028,0102)", f.high_bit, "at least BitsStored - 1 = " + std::to_string(f.bits_stored - 1));
    if (f.pixel_representation > 1) bad("PixelRepresentation (0028,0103)", f.pixel_representation, "0 or 1");
  }

private:
  void pixel_checks(std::uint64_t len, bool encapsulated) {
    facts_.has_pixel_data = true;
    check_fields();
    const DicomFacts& f = facts_;
    if (f.rows < 1 || f.columns < 1 || f.bits_allocated < 1)
      fail("pixel data without Rows (0028,0010), Columns (0028,0011) or BitsAllocated (0028,0100)");
    if (encapsulated || encapsulated_) return; // fragments were checked to lie in the file
    // YBR_FULL_422 / YBR_PARTIAL_422 store two samples per pixel (chroma shared by pixel pairs).
    const bool pairs = f.samples == 3 && f.photometric.size() > 4 &&
                       f.photometric.compare(f.photometric.size() - 4, 4, "_422") == 0;
    const double need = std::ceil(static_cast<double>(f.rows) * static_cast<double>(f.columns) *
                                  static_cast<double>(pairs ? 2 : f.samples) * static_cast<double>(f.frames) *
                                  static_cast<double>(f.bits_allocated) / 8.0);
    if (static_cast<double>(len) < need)
      fail("truncated pixel data: " + std::to_string(len) + " bytes, Rows × Columns × BitsAllocated/8 × "
           "SamplesPerPixel × NumberOfFrames = " + std::to_string(f.rows) + " × " + std::to_string(f.columns) +
           " × " + std::to_string(f.bits_allocated) + "/8 × " + std::to_string(f.samples) + " × " +
           std::to_string(f.frames) + " = " + error_number(need));
  }

  std::ifstream in_;
  fs::path file_;
  std::uint64_t size_;
  bool explicit_ = true, big_ = false, encapsulated_ = false;
  std::uint32_t last_tag_ = 0;
  DicomFacts facts_;
};

/// Checks one DICOM file's structure and geometry tags before GDCM reads it: FormatError naming
/// the file for truncated elements or pixel data, and for a PixelSpacing, ImageOrientationPatient
/// or ImagePositionPatient that is present but not usable (GDCM replaces a zero spacing by 1 mm).
void check_dicom_file(const fs::path& file, const ImageReadOptions& opt) {
  std::error_code ec;
  const auto size = fs::file_size(file, ec);
  if (ec) throw IoError("cannot read " + quoted(file) + ": " + ec.message());
  DicomScanner scanner(file, static_cast<std::uint64_t>(size));
  const DicomFacts f = scanner.scan();
  scanner.check_fields();
  if (f.rows > 0 && f.columns > 0 && f.bits_allocated > 0) { // GDCM's decoded frame buffer
    const double bytes = static_cast<double>(f.rows) * static_cast<double>(f.columns) *
                         static_cast<double>(f.samples) * static_cast<double>(std::max<std::int64_t>(f.frames, 1)) *
                         static_cast<double>(f.bits_allocated) / 8.0;
    check_memory(bytes > 1.8e19 ? std::numeric_limits<std::uint64_t>::max() : static_cast<std::uint64_t>(bytes), opt,
                 file, std::to_string(f.columns) + "×" + std::to_string(f.rows) + "×" + std::to_string(f.frames) +
                           " DICOM image (" + std::to_string(f.bits_allocated) + " bits × " +
                           std::to_string(f.samples) + " samples)");
  }
  if (!f.transfer_syntax.empty() && f.transfer_syntax == "1.2.840.10008.1.2.1.99") return;
  if (!f.has_pixel_data && f.rows > 0)
    throw FormatError(quoted(file) + ": corrupt DICOM file: no pixel data (7FE0,0010) (truncated?)");
  if (f.frame_increment && !f.frames_given) // GDCM asserts on this combination
    throw FormatError(quoted(file) + ": FrameIncrementPointer (0028,0009) without NumberOfFrames (0028,0008)");
  const auto list = [](const std::vector<double>& v) {
    std::string s;
    for (std::size_t k = 0; k < v.size(); ++k) s += (k ? "\\" : "") + error_number(v[k]);
    return s;
  };
  if (!f.pixel_spacing.empty()) {
    const auto& s = f.pixel_spacing;
    // Beyond 1 km a spacing is corrupt, and the image's extent would overflow later arithmetic.
    constexpr double kMaxSpacing = 1e6;
    if (s.size() != 2 || !(s[0] > 0 && s[0] <= kMaxSpacing && s[1] > 0 && s[1] <= kMaxSpacing))
      throw FormatError(quoted(file) + ": PixelSpacing (0028,0030) = " + list(s) +
                        " (two positive row and column spacings, at most 1e6 mm)");
  }
  if (!f.orientation.empty()) {
    const auto& o = f.orientation;
    bool ok = o.size() == 6 && std::all_of(o.begin(), o.end(), [](double v) { return std::isfinite(v); });
    if (ok) {
      const Vec3d r(o[0], o[1], o[2]), c(o[3], o[4], o[5]);
      ok = r.norm() > 1e-6 && c.norm() > 1e-6 && std::abs(r.normalized().dot(c.normalized())) < 1e-3;
    }
    if (!ok)
      throw FormatError(quoted(file) + ": ImageOrientationPatient (0020,0037) = " + list(o) +
                        " (two finite, non-zero, orthogonal direction cosines)");
  }
  if (!f.position.empty()) {
    const auto& p = f.position;
    if (p.size() != 3 || !std::all_of(p.begin(), p.end(), [](double v) { return std::isfinite(v); }))
      throw FormatError(quoted(file) + ": ImagePositionPatient (0020,0032) = " + list(p) + " (three finite numbers)");
  }
}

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
  check_dicom_file(file, opt);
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

/// GDCM's series grouping parses every file of the folder (and asserts on a corrupt one), so each
/// file of `dir` that carries the DICM magic is walked by check_dicom_file first, in name order.
void check_folder_files(const fs::path& dir, const ImageReadOptions& opt) {
  std::error_code ec;
  std::vector<fs::path> entries;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::error_code ec2;
    if (e.is_regular_file(ec2)) entries.push_back(e.path());
  }
  if (ec) throw IoError("cannot read the folder " + quoted(dir) + ": " + ec.message());
  std::sort(entries.begin(), entries.end());
  for (const auto& f : entries)
    if (has_dicom_magic(f)) check_dicom_file(f, opt);
}

ImageReadResult read_dicom_impl(const fs::path& path, const ImageReadOptions& opt) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return read_single(path, opt);

  check_folder_files(path, opt);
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
    check_dicom_file(f, opt); // before GDCM parses it (it asserts on truncated pixel data)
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
  std::string why;
  if (!g.valid(&why)) throw FormatError(quoted(path) + ": invalid DICOM series geometry: " + why);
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

} // namespace

ImageReadResult read_dicom(const fs::path& path, const ImageReadOptions& opt) {
  try {
    return read_dicom_impl(path, opt);
  } catch (const std::bad_alloc&) {
    throw InputError("cannot read " + quoted(path) + ": out of memory");
  }
}

} // namespace anatomesh::detail
