// Replay driver of a fuzz target for builds without libFuzzer (GCC): runs
// LLVMFuzzerTestOneInput once on every file named on the command line, and on every regular file
// (sorted by name) in the folders named there. Exit 0 when all ran; a finding aborts or throws.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

bool run_file(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) {
    std::fprintf(stderr, "replay: cannot open '%s'\n", p.c_str());
    return false;
  }
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::fprintf(stderr, "replay: %s (%zu bytes)\n", p.c_str(), bytes.size());
  // A copy of exactly the input's size, so that reads past the end are seen by sanitizers.
  std::vector<std::uint8_t> exact(bytes.begin(), bytes.end());
  LLVMFuzzerTestOneInput(exact.empty() ? nullptr : exact.data(), exact.size());
  return true;
}

} // namespace

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  int files = 0;
  for (int i = 1; i < argc; ++i) {
    const fs::path arg(argv[i]);
    std::error_code ec;
    if (fs::is_directory(arg, ec)) {
      std::vector<fs::path> list;
      for (const auto& e : fs::directory_iterator(arg))
        if (e.is_regular_file()) list.push_back(e.path());
      std::sort(list.begin(), list.end());
      for (const auto& p : list) files += run_file(p) ? 1 : 0;
    } else if (run_file(arg)) {
      ++files;
    } else {
      return 1;
    }
  }
  if (files == 0) {
    std::fprintf(stderr, "replay: no input files\n");
    return 1;
  }
  std::fprintf(stderr, "replay: %d inputs ran\n", files);
  return 0;
}
