#include "support/paths.hpp"

#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;

namespace anatomesh::test {

fs::path source_dir() { return fs::path(ANATOMESH_SOURCE_DIR); }
fs::path shared_data_dir() { return source_dir().parent_path() / "shared" / "data"; }
fs::path itk_examples_dir() {
  return fs::path("/usr/share/doc/insighttoolkit5-examples/examples/Data");
}
fs::path nibabel_data_dir() {
  return fs::path("/usr/lib/python3/dist-packages/nibabel/tests/data");
}
fs::path pydicom_data_dir() {
  return fs::path("/usr/lib/python3/dist-packages/pydicom/data/test_files");
}
fs::path cli_path() { return fs::path(ANATOMESH_CLI); }

fs::path scratch_dir(const std::string& test_name) {
  fs::path base = fs::temp_directory_path() / ("anatomesh-test-" + std::to_string(::getpid()));
  fs::path dir = base / test_name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  static struct Cleaner {
    fs::path b;
    ~Cleaner() {
      std::error_code ec;
      if (!b.empty() && std::getenv("ANATOMESH_KEEP_TEST_FILES") == nullptr) fs::remove_all(b, ec);
    }
  } cleaner{base};
  return dir;
}

static std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

RunResult run_cli(const std::string& args) {
  static int counter = 0;
  fs::path dir = fs::temp_directory_path() /
                 ("anatomesh-cli-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  fs::create_directories(dir);
  const std::string cmd = "'" + cli_path().string() + "' " + args + " >'" +
                          (dir / "out").string() + "' 2>'" + (dir / "err").string() + "' </dev/null";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = slurp(dir / "out");
  r.err = slurp(dir / "err");
  std::error_code ec;
  fs::remove_all(dir, ec);
  return r;
}

} // namespace anatomesh::test
