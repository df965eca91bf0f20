#include "anatomesh/io/provenance.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"

#include <chrono>
#include <ctime>
#include <fstream>

namespace fs = std::filesystem;

namespace anatomesh {

fs::path sidecar_path(const fs::path& output) {
  fs::path p = output;
  p += ".json";
  return p;
}

nlohmann::json provenance_json(const Provenance& p) {
  nlohmann::json j;
  j["generator"] = "anatomesh";
  j["version"] = std::string(version());
  j["command_line"] = p.command_line;
  j["coordinate_system"] = p.coordinate_system;
  j["units"] = "mm";
  auto inputs = nlohmann::json::array();
  for (const auto& in : p.inputs) {
    nlohmann::json e;
    e["path"] = in.string();
    std::error_code ec;
    if (fs::exists(in, ec)) e["sha256"] = sha256_file(in);
    inputs.push_back(e);
  }
  j["inputs"] = inputs;
  j["parameters"] = p.parameters;
  j["metrics"] = p.metrics;
  const auto now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  j["created"] = buf;
  return j;
}

void write_json_file(const nlohmann::json& j, const fs::path& path, bool force) {
  AtomicOutput out(path, force);
  {
    std::ofstream f(out.temp_path());
    if (!f) throw IoError("cannot write '" + path.string() + "'");
    f << j.dump(2) << "\n";
    if (!f) throw IoError("cannot write '" + path.string() + "' (disk full?)");
  }
  out.commit();
}

void write_sidecar(const fs::path& output, const Provenance& p, bool force) {
  write_json_file(provenance_json(p), sidecar_path(output), force);
}

} // namespace anatomesh
