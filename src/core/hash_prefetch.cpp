#include "anatomesh/core/hash_prefetch.hpp"

#include "anatomesh/core/fs.hpp"

#include <future>
#include <map>
#include <mutex>

namespace fs = std::filesystem;

namespace anatomesh {
namespace {

struct Prefetch {
  std::shared_future<std::string> hash;
  std::uintmax_t size = 0;
  fs::file_time_type mtime;
};

struct Registry {
  std::mutex mutex;
  std::map<std::string, Prefetch> entries; // futures of std::async: destruction waits for them
};

Registry& registry() {
  static Registry r;
  return r;
}

thread_local bool t_hashing = false; // the background thread's own sha256_file call

std::string key_of(const fs::path& p) {
  std::error_code ec;
  const fs::path a = fs::absolute(p, ec);
  return (ec ? p : a).lexically_normal().string();
}

/// Size and modification time, or false when `p` is not a regular file.
bool stamp(const fs::path& p, std::uintmax_t& size, fs::file_time_type& mtime) {
  std::error_code ec;
  if (!fs::is_regular_file(p, ec)) return false;
  size = fs::file_size(p, ec);
  if (ec) return false;
  mtime = fs::last_write_time(p, ec);
  return !ec;
}

} // namespace

void prefetch_sha256(const fs::path& path) {
  Prefetch e;
  if (!stamp(path, e.size, e.mtime)) return;
  const std::string key = key_of(path);
  Registry& r = registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  if (r.entries.count(key)) return;
  // Normal priority: a lowered one would starve the hash on a loaded machine just when the
  // command waits for it (and an unprivileged process cannot raise it back).
  e.hash = std::async(std::launch::async, [path] {
             t_hashing = true;
             return sha256_file(path);
           }).share();
  r.entries.emplace(key, std::move(e));
}

namespace detail {

std::optional<std::string> prefetched_sha256(const fs::path& path) {
  if (t_hashing) return std::nullopt;
  std::shared_future<std::string> hash;
  std::uintmax_t size = 0;
  fs::file_time_type mtime;
  {
    Registry& r = registry();
    std::lock_guard<std::mutex> lock(r.mutex);
    const auto it = r.entries.find(key_of(path));
    if (it == r.entries.end()) return std::nullopt;
    hash = it->second.hash;
    size = it->second.size;
    mtime = it->second.mtime;
  }
  std::uintmax_t now_size = 0;
  fs::file_time_type now_mtime;
  if (!stamp(path, now_size, now_mtime) || now_size != size || now_mtime != mtime) return std::nullopt;
  return hash.get(); // rethrows the hashing's IoError
}

} // namespace detail
} // namespace anatomesh
