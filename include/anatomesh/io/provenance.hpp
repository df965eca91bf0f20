#pragma once
/// \file
/// Provenance sidecars: every output `X` may get `X.json` recording the command line, the version,
/// the inputs' SHA-256, the parameters, the coordinate system and the metrics the command computed.

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace anatomesh {

struct Provenance {
  std::string command_line;
  std::vector<std::filesystem::path> inputs;
  nlohmann::json parameters = nlohmann::json::object();
  std::string coordinate_system = "LPS"; ///< of the output's points ("LPS" or "RAS")
  nlohmann::json metrics = nlohmann::json::object();
};

/// The sidecar path for an output: `out.vtp` → `out.vtp.json`.
std::filesystem::path sidecar_path(const std::filesystem::path& output);

/// The JSON object written to the sidecar (inputs hashed here).
nlohmann::json provenance_json(const Provenance& p);

/// Writes `sidecar_path(output)` atomically.
void write_sidecar(const std::filesystem::path& output, const Provenance& p, bool force);

/// Writes any JSON value to `path` atomically (pretty-printed, 2 spaces).
void write_json_file(const nlohmann::json& j, const std::filesystem::path& path, bool force);

} // namespace anatomesh
