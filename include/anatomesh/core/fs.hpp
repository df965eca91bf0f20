#pragma once
/// \file
/// File-system helpers that every writer uses: no partial outputs (write to a temporary file in
/// the target folder, then rename), no silent overwrites (an existing output needs `force`),
/// content hashes for provenance, and the library version.

#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>
#include <cstdint>

namespace anatomesh {

/// The library version, e.g. "0.1.0".
std::string_view version();

/// Throws IoError naming `path` when its folder does not exist, or when it exists and `force`
/// is false ("'out.vtp' exists (use --force to overwrite)").
void check_output_path(const std::filesystem::path& path, bool force);

/// A temporary file beside `final_path` whose name ends with the same file name, so that
/// writers that choose the format by extension (ITK, VTK) see the right one:
/// `dir/.anatomesh-tmp-<pid>-<n>-<name>`. `commit()` renames it over `final_path`; the destructor
/// removes it when not committed (an exception unwound past it).
class AtomicOutput {
public:
  AtomicOutput(std::filesystem::path final_path, bool force);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::filesystem::path& temp_path() const { return temp_; }
  const std::filesystem::path& final_path() const { return final_; }
  /// Also moves companions written next to the temp file: `temp + suffix` → `final + suffix`
  /// is NOT done automatically; use `add_companion` for such files (e.g. .raw of .mhd).
  void add_companion(const std::filesystem::path& temp_companion,
                     const std::filesystem::path& final_companion);
  /// Renames the temporary file(s) into place. Throws IoError on failure.
  void commit();

private:
  std::filesystem::path final_, temp_;
  std::vector<std::pair<std::filesystem::path, std::filesystem::path>> companions_;
  bool committed_ = false;
};

/// Lower-case hex SHA-256 of a file's bytes (of every file, recursively sorted, for a folder).
std::string sha256_file(const std::filesystem::path& path);

/// Physical memory of this machine in bytes (0 when unknown): readers refuse headers whose pixel
/// data would need more.
std::uint64_t physical_memory_bytes();

} // namespace anatomesh
