#include "anatomesh/core/fs.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/hash_prefetch.hpp"

#include <openssl/evp.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <memory>
#include <unistd.h>

namespace fs = std::filesystem;

namespace anatomesh {

std::string_view version() { return ANATOMESH_VERSION; }

void check_output_path(const fs::path& path, bool force) {
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(parent, ec))
    throw IoError("cannot write '" + path.string() + "': folder '" + parent.string() +
                  "' does not exist");
  if (fs::exists(path, ec)) {
    if (fs::is_directory(path, ec))
      throw IoError("cannot write '" + path.string() + "': it is a folder");
    if (!force)
      throw IoError("output '" + path.string() + "' exists (use --force to overwrite)");
  }
}

namespace {
std::atomic<int> g_tmp_counter{0};
}

AtomicOutput::AtomicOutput(fs::path final_path, bool force) : final_(std::move(final_path)) {
  check_output_path(final_, force);
  const fs::path parent = final_.has_parent_path() ? final_.parent_path() : fs::path(".");
  temp_ = parent / (".anatomesh-tmp-" + std::to_string(::getpid()) + "-" +
                    std::to_string(g_tmp_counter++) + "-" + final_.filename().string());
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) {
    std::error_code ec;
    fs::remove(temp_, ec);
    for (auto& [t, f] : companions_) fs::remove(t, ec);
  }
}

void AtomicOutput::add_companion(const fs::path& temp_companion, const fs::path& final_companion) {
  companions_.emplace_back(temp_companion, final_companion);
}

void AtomicOutput::commit() {
  std::error_code ec;
  if (!fs::exists(temp_, ec))
    throw IoError("writing '" + final_.string() + "' produced no file");
  for (auto& [t, f] : companions_) {
    fs::rename(t, f, ec);
    if (ec) throw IoError("cannot rename '" + t.string() + "' to '" + f.string() + "': " + ec.message());
  }
  fs::rename(temp_, final_, ec);
  if (ec)
    throw IoError("cannot rename '" + temp_.string() + "' to '" + final_.string() +
                  "': " + ec.message());
  committed_ = true;
}

namespace {
void hash_file_into(EVP_MD_CTX* ctx, const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot read '" + path.string() + "'");
  std::array<char, 1 << 16> buf{};
  while (in) {
    in.read(buf.data(), buf.size());
    const auto n = in.gcount();
    if (n > 0) EVP_DigestUpdate(ctx, buf.data(), static_cast<std::size_t>(n));
  }
}
} // namespace

std::string sha256_file(const fs::path& path) {
  if (auto h = detail::prefetched_sha256(path)) return *h; // started by prefetch_sha256
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> ctx(EVP_MD_CTX_new(), EVP_MD_CTX_free);
  if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1)
    throw Error("SHA-256 is unavailable");
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    std::vector<fs::path> files;
    for (auto& e : fs::recursive_directory_iterator(path))
      if (e.is_regular_file()) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (auto& f : files) hash_file_into(ctx.get(), f);
  } else {
    hash_file_into(ctx.get(), path);
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx.get(), md, &len);
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned i = 0; i < len; ++i) {
    out += hex[md[i] >> 4];
    out += hex[md[i] & 15];
  }
  return out;
}

std::uint64_t physical_memory_bytes() {
  const long pages = ::sysconf(_SC_PHYS_PAGES);
  const long page = ::sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page <= 0) return 0;
  return static_cast<std::uint64_t>(pages) * static_cast<std::uint64_t>(page);
}

} // namespace anatomesh
