#pragma once
// The virtual file system of the MetaImage and NRRD header targets: a data file exists unless
// its name contains "missing"; its size is 240 bytes (a 4×5×6 int16 image) unless the name holds
// a number after '@' ("img@100.raw" is 100 bytes). The memory check refuses more than
// k_max_bytes.
#include "fuzz_common.hpp"

#include "detail/meta_nrrd_check.hpp"

#include <charconv>
#include <optional>
#include <string>

namespace anatomesh::fuzz {

inline detail::HeaderEnv header_env(bool allow_external) {
  detail::HeaderEnv env;
  env.size_of = [](const std::string& name) -> std::optional<std::uint64_t> {
    if (name.find("missing") != std::string::npos) return std::nullopt;
    const auto at = name.find('@');
    std::uint64_t n = 240;
    if (at != std::string::npos) {
      const char* b = name.data() + at + 1;
      std::from_chars(b, name.data() + name.size(), n);
    }
    return n;
  };
  env.memory = [](std::uint64_t bytes, const std::string& what) {
    if (bytes > k_max_bytes) throw InputError("'fuzz': the " + what + " is too large");
  };
  env.allow_external_data = allow_external;
  return env;
}

} // namespace anatomesh::fuzz
