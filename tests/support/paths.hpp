#pragma once
/// Paths of data the tests use: Debian packages installed by scripts/setup, ../shared/data
/// beside the project (optional: tests that need it skip with a message), and a scratch folder.
#include <filesystem>
#include <string>

namespace anatomesh::test {

/// The project's source root.
std::filesystem::path source_dir();
/// ../shared/data relative to the project root (may not exist).
std::filesystem::path shared_data_dir();
/// /usr/share/doc/insighttoolkit5-examples/examples/Data (Debian insighttoolkit5-examples).
std::filesystem::path itk_examples_dir();
/// nibabel's and pydicom's test data folders (Debian python3-nibabel, python3-pydicom).
std::filesystem::path nibabel_data_dir();
std::filesystem::path pydicom_data_dir();
/// The built `anatomesh` executable.
std::filesystem::path cli_path();
/// A fresh, empty folder for this test (under the build's temp area); removed at exit.
std::filesystem::path scratch_dir(const std::string& test_name);

/// Result of running the CLI.
struct RunResult {
  int exit_code = -1;
  std::string out, err;
};
/// Runs `anatomesh <args>` (args passed through /bin/sh: quote paths), capturing stdout and stderr.
RunResult run_cli(const std::string& args);

} // namespace anatomesh::test
