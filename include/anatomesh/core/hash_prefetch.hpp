#pragma once
/// \file
/// Input hashes computed while a command works: a command that will record an input's SHA-256
/// in a sidecar (provenance.hpp) can start hashing it early on a background thread, so that the
/// hash fills the time the command's own threads leave a core idle (serial steps, writing)
/// instead of adding a pass over the file at the end. For a 512 MiB volume the hash is about 0.3 s of CPU (docs/performance.md).

#include <filesystem>
#include <optional>
#include <string>

namespace anatomesh {

/// Starts hashing `path` as `sha256_file` would, in the background. Later `sha256_file` calls
/// for the same path wait for that hash and return it, as long as the file's size and
/// modification time are still those seen when the hashing started (else they hash anew).
/// Does nothing for a path that is not a regular file or is being hashed already.
void prefetch_sha256(const std::filesystem::path& path);

namespace detail {
/// The prefetched hash of `path` (waiting for it; its IoError, if it failed), or nullopt when
/// none was started or the file changed since. Called by `sha256_file`.
std::optional<std::string> prefetched_sha256(const std::filesystem::path& path);
} // namespace detail

} // namespace anatomesh
