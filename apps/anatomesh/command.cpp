#include "command.hpp"

#include "anatomesh/mesh/mesh_check.hpp" // mesh checks in the summary
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/report/slices.hpp"

#include <fmt/format.h>

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <mutex>
#include <new>
#include <sstream>

namespace fs = std::filesystem;

namespace anatomesh::cli {

namespace {

std::map<std::string, CommandInfo>& registry() {
  static std::map<std::string, CommandInfo> r;
  return r;
}

// SIGINT → cancel the running command's progress (it throws Cancelled at its next check).
std::atomic<Progress*> g_progress{nullptr};
std::mutex g_stderr_mutex;

extern "C" void on_sigint(int) {
  if (Progress* p = g_progress.load()) p->cancel();
  std::signal(SIGINT, SIG_DFL); // a second Ctrl-C kills immediately
}

std::string shell_quote(const std::string& s) {
  const bool plain = !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) {
    return std::isalnum(c) || std::string_view("-_./=,:+@%").find(static_cast<char>(c)) !=
                                  std::string_view::npos;
  });
  if (plain) return s;
  std::string out = "'";
  for (char c : s) {
    if (c == '\'')
      out += "'\\''";
    else
      out += c;
  }
  return out + "'";
}

std::string help_footer(const CommandInfo& info) {
  std::ostringstream f;
  if (!info.description.empty()) f << "\n" << info.description << "\n";
  f << "\nStandard options: --force --quiet --verbose --threads N --json --version --help.\n"
       "Exit codes: 0 success, 1 runtime or input error, 2 usage error.\n";
  if (!info.examples.empty()) {
    f << "\nExamples:\n";
    for (const auto& e : info.examples) f << "  " << e << "\n";
  }
  if (!info.references.empty()) {
    f << "\nReferences:\n";
    for (const auto& r : info.references) f << "  " << r << "\n";
  }
  return f.str();
}

} // namespace

// ---------------------------------------------------------------------------------------------
// CliProgress

CliProgress::CliProgress(bool quiet, bool tty)
    : quiet_(quiet), tty_(tty), throttle_(1.0, tty ? 0.5 : 5.0) {}

CliProgress::~CliProgress() { finish_line(); }

void CliProgress::finish_line() {
  std::lock_guard lock(g_stderr_mutex);
  if (line_open_) {
    std::fputc('\n', stderr);
    std::fflush(stderr);
    line_open_ = false;
  }
}

void CliProgress::on_progress(double fraction, const std::string& stage) {
  if (quiet_) return;
  std::lock_guard lock(g_stderr_mutex);
  const int pct = static_cast<int>(std::lround(std::clamp(fraction, 0.0, 1.0) * 100.0));
  const std::string name = stage.empty() ? "working" : stage;
  if (name != last_stage_) {
    if (line_open_) std::fputc('\n', stderr);
    line_open_ = false;
    last_stage_ = name;
  }
  if (!throttle_.show(fraction, name)) return;
  if (tty_) {
    constexpr int width = 30;
    const int filled = pct * width / 100;
    std::fprintf(stderr, "\r%s [%s%s] %3d%%", name.c_str(), std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), pct);
    line_open_ = true;
    if (pct >= 100) {
      std::fputc('\n', stderr);
      line_open_ = false;
    }
  } else {
    std::fprintf(stderr, "%s: %d%%\n", name.c_str(), pct);
  }
  std::fflush(stderr);
}

// ---------------------------------------------------------------------------------------------
// Context

Context::Context(std::string command, StandardOptions options, std::string command_line)
    : command_(std::move(command)), options_(options), command_line_(std::move(command_line)),
      progress_(options.quiet, ::isatty(STDERR_FILENO) != 0) {}

Context::ScopedTimer::~ScopedTimer() {
  const auto dt = std::chrono::steady_clock::now() - t0_;
  ctx_.seconds_[static_cast<std::size_t>(phase_)] += std::chrono::duration<double>(dt).count();
}

nlohmann::json Context::summary() const {
  nlohmann::json j;
  j["command"] = command_;
  j["version"] = std::string(version());
  j["threads"] = thread_count();
  j["seconds"] = {{"read", seconds(Phase::read)},
                  {"compute", seconds(Phase::compute)},
                  {"write", seconds(Phase::write)}};
  return j;
}

nlohmann::json Context::output_summary(const std::string& input, const std::string& output,
                                       const nlohmann::json& parameters,
                                       const nlohmann::json& metrics) const {
  nlohmann::json j = summary();
  j["input"] = input;
  j["output"] = output;
  j["parameters"] = parameters;
  j["metrics"] = metrics;
  j["sidecar"] = output + ".json";
  return j;
}

void Context::finish(nlohmann::json j) const {
  if (!options_.json) return;
  const auto base = summary();
  // Keep command-specific timings (e.g. "deform") beside the standard read/compute/write.
  nlohmann::json secs = j.contains("seconds") && j["seconds"].is_object() ? j["seconds"]
                                                                          : nlohmann::json::object();
  secs.update(base["seconds"]);
  j["seconds"] = secs;
  j["threads"] = base["threads"];
  if (!j.contains("command")) j["command"] = command_;
  std::cout << j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) << std::endl;
}

void Context::info(const std::string& msg) const {
  if (options_.quiet) return;
  std::lock_guard lock(g_stderr_mutex);
  std::cerr << msg << "\n";
}

void Context::verbose(const std::string& msg) const {
  if (!options_.verbose || options_.quiet) return;
  std::lock_guard lock(g_stderr_mutex);
  std::cerr << msg << "\n";
}

void Context::warn(const std::string& msg) const {
  if (options_.quiet) return;
  std::lock_guard lock(g_stderr_mutex);
  std::cerr << "anatomesh: warning: " << msg << "\n";
}

void Context::check_output(const fs::path& path) const {
  std::error_code ec;
  fs::path key = fs::weakly_canonical(fs::absolute(path, ec), ec); // resolves links and ".."
  if (ec) key = fs::absolute(path).lexically_normal();
  if (std::find(outputs_.begin(), outputs_.end(), key) != outputs_.end())
    throw ParameterError("'" + path.string() +
                         "' would be written twice by this command (named for two "
                         "outputs, or for an output and another's sidecar <output>.json)");
  check_output_path(path, options_.force);
  outputs_.push_back(std::move(key));
}

void Context::check_output_with_sidecar(const fs::path& path) const {
  check_output(path);
  check_output(fs::path(path.string() + ".json"));
}

void Context::check_image_output(const fs::path& path, bool sidecar) const {
  sidecar ? check_output_with_sidecar(path) : check_output(path);
  check_image_output_format(path);
}

void Context::check_mesh_output(const fs::path& path, bool sidecar) const {
  sidecar ? check_output_with_sidecar(path) : check_output(path);
  check_mesh_output_format(path);
}

void Context::write_sidecar(const fs::path& output, const std::vector<fs::path>& inputs,
                            const nlohmann::json& parameters, const nlohmann::json& metrics,
                            const std::string& coordinate_system) const {
  Provenance p;
  p.command_line = command_line_;
  p.inputs = inputs;
  p.parameters = parameters;
  p.metrics = metrics;
  p.coordinate_system = coordinate_system;
  anatomesh::write_sidecar(output, p, options_.force);
}

// ---------------------------------------------------------------------------------------------
// Registry and helpers

Registrar::Registrar(CommandInfo info) {
  auto name = info.name;
  registry().insert_or_assign(std::move(name), std::move(info));
}

std::vector<const CommandInfo*> registered_commands() {
  std::vector<const CommandInfo*> out;
  for (const auto& [name, info] : registry()) out.push_back(&info);
  return out;
}

namespace {
template <class T>
void require_finite_samples(const Image<T>& im, const std::string& path, const std::string& what) {
  if constexpr (std::is_floating_point_v<T>) {
    std::int64_t nan = 0, inf = 0;
    for (std::int64_t i = 0; i < im.count(); ++i) {
      nan += std::isnan(im[i]) ? 1 : 0;
      inf += std::isinf(im[i]) ? 1 : 0;
    }
    if (nan == 0 && inf == 0) return;
    throw InputError("'" + path + "' has " + std::to_string(nan) + " NaN and " +
                     std::to_string(inf) + " infinite samples: " + what +
                     " needs finite intensities");
  }
}
} // namespace

void require_finite(const AnyImage& image, const std::string& path, const std::string& what) {
  std::visit([&](const auto& im) { require_finite_samples(im, path, what); }, image);
}

void require_finite(const Image<float>& image, const std::string& path, const std::string& what) {
  require_finite_samples(image, path, what);
}

void add_assume_ras_flag(CLI::App& app, bool& flag) {
  app.add_flag("--assume-ras", flag,
               "read mesh files that do not say their coordinate system as RAS (3D Slicer's, "
               "x and y negated) instead of LPS; a file that says is read as it says");
}

MeshReadOptions mesh_read_options(bool assume_ras) {
  return {.assume = assume_ras ? CoordinateSystem::RAS : CoordinateSystem::LPS};
}

void add_allow_external_data_flag(CLI::App& app, bool& flag) {
  app.add_flag("--allow-external-data", flag,
               "let a MetaImage or NRRD header name a data file outside its own folder (an "
               "absolute path or one through '..'); refused by default");
}

ImageReadOptions image_read_options(bool allow_external_data) {
  ImageReadOptions o;
  o.allow_external_data = allow_external_data;
  return o;
}

CLI::Validator real_range(double lo, double hi) {
  const std::string bounds = "[" + error_number(lo) + ", " + error_number(hi) + "]";
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v)) return "must be a number, got '" + text + "'";
        if (!(v >= lo && v <= hi)) return "must be in " + bounds + ", got " + text;
        return {};
      },
      "in " + bounds);
}

std::vector<double> parse_numbers(const std::string& text, std::size_t n, const std::string& what) {
  std::vector<double> out;
  std::string item;
  std::istringstream in(text);
  auto bad = [&] {
    return ParameterError(what + ": expected " + std::to_string(n) +
                          " comma-separated finite numbers, got '" + text + "'");
  };
  while (std::getline(in, item, ',')) {
    const char* b = item.c_str();
    char* e = nullptr;
    errno = 0;
    const double v = std::strtod(b, &e);
    while (e != nullptr && (*e == ' ' || *e == '\t')) ++e;
    if (e == b || (e != nullptr && *e != '\0') || errno == ERANGE || !std::isfinite(v)) throw bad();
    out.push_back(v);
  }
  if (!text.empty() && text.back() == ',') throw bad();
  if (out.size() != n) throw bad();
  return out;
}

// ---------------------------------------------------------------------------------------------
// main

int run_main(int argc, char** argv) {
  CLI::App app{"anatomesh: anatomical models from medical images.\n"
               "Run 'anatomesh COMMAND --help' for a command's options."};
  app.name("anatomesh");
  app.set_version_flag("--version", std::string(version()));
  app.require_subcommand(1);

  StandardOptions std_opts;
  struct Entry {
    const CommandInfo* info;
    CLI::App* app;
    std::unique_ptr<Command> command;
  };
  std::vector<Entry> entries;
  for (const CommandInfo* info : registered_commands()) {
    CLI::App* sub = app.add_subcommand(info->name, info->synopsis);
    sub->footer(help_footer(*info));
    sub->set_version_flag("--version", std::string(version()));
    sub->add_flag("--force", std_opts.force, "overwrite existing outputs");
    sub->add_flag("--quiet", std_opts.quiet, "no logs or progress on stderr");
    sub->add_flag("--verbose", std_opts.verbose, "more logs on stderr");
    sub->add_option("--threads", std_opts.threads, "worker threads (0 = serial; default all cores)")
        ->check(CLI::Range(0, 4096));
    sub->add_flag("--json", std_opts.json, "print a machine-readable JSON summary on stdout");
    auto cmd = info->make();
    cmd->add_options(*sub);
    // Standard options may follow a method word too (`segment em IN OUT --json`): nested
    // subcommands pass options they do not know to their command.
    for (CLI::App* nested : sub->get_subcommands([](CLI::App*) { return true; }))
      nested->fallthrough();
    entries.push_back({info, sub, std::move(cmd)});
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {
    return app.exit(e); // --help, --version: printed on stdout, exit 0
  } catch (const CLI::ParseError& e) {
    std::string msg = e.what();
    while (!msg.empty() && msg.back() == '\n') msg.pop_back();
    std::cerr << "anatomesh: usage error: " << msg << "\n";
    std::string which;
    for (const auto& en : entries)
      if (en.app->parsed()) which = " " + en.info->name;
    std::cerr << "Run 'anatomesh" << which << " --help' for usage.\n";
    return 2;
  }

  Entry* chosen = nullptr;
  for (auto& en : entries)
    if (en.app->parsed()) chosen = &en;
  if (chosen == nullptr) {
    std::cerr << "anatomesh: usage error: a command is required\n";
    return 2;
  }

  std::string command_line = "anatomesh";
  for (int i = 1; i < argc; ++i) command_line += " " + shell_quote(argv[i]);

  if (std_opts.quiet) std_opts.verbose = false;
  try {
    if (std_opts.threads >= 0) set_threads(std_opts.threads);
    Context ctx(chosen->info->name, std_opts, command_line);
    g_progress.store(&ctx.progress());
    std::signal(SIGINT, on_sigint);
    struct Unhook {
      ~Unhook() {
        std::signal(SIGINT, SIG_DFL);
        g_progress.store(nullptr);
      }
    } unhook;
    try {
      chosen->command->run(ctx);
    } catch (...) {
      ctx.progress().finish_line();
      throw;
    }
    std::cout.flush();
    if (!std::cout) {
      std::cerr << "anatomesh: error: cannot write to standard output\n";
      return 1;
    }
    return 0;
  } catch (const UsageError& e) { // options that do not go together: exit 2, one line
    std::cerr << "anatomesh: usage error: " << e.what() << " (see 'anatomesh "
              << chosen->info->name << " --help')\n";
    return 2;
  } catch (const std::bad_alloc&) {
    std::cerr << "anatomesh: error: out of memory\n";
  } catch (const std::exception& e) {
    std::string msg = e.what();
    // One line: fold embedded newlines (ITK/VTK messages can have them).
    std::replace(msg.begin(), msg.end(), '\n', ' ');
    while (!msg.empty() && msg.back() == ' ') msg.pop_back();
    std::cerr << "anatomesh: error: " << (msg.empty() ? "unknown error" : msg) << "\n";
  } catch (...) {
    std::cerr << "anatomesh: error: unknown error\n";
  }
  return 1;
}

Vec3d parse_world_point(const Context& ctx, const std::string& text, const ImageGeometry& g,
                        const std::string& image) {
  const auto v = parse_numbers(text, 3, "--world");
  const Vec3d p(v[0], v[1], v[2]);
  const Vec3d ijk = g.world_to_index(p);
  for (int a = 0; a < 3; ++a)
    if (ijk[a] < -0.5 || ijk[a] > double(g.size[std::size_t(a)]) - 0.5) {
      ctx.warn("--world " + text + " lies outside '" + image + "': some panels are black");
      break;
    }
  return p;
}

nlohmann::json enclosed_volume(const TriMesh& mesh, const MeshTopology& topo) {
  if (!topo.closed || !topo.oriented) return nullptr;
  return mesh_volume(mesh);
}

std::string volume_text(const nlohmann::json& volume_mm3, std::string_view unit) {
  return volume_mm3.is_null() ? std::string("undefined")
                              : fmt::format("{:.6g} {}", volume_mm3.get<double>(), unit);
}

MeshCheck mesh_check(const TriMesh& mesh) { return check_mesh(mesh, {.max_listed = 20}); }

nlohmann::json enclosed_volume(const TriMesh& mesh, const MeshCheck& check) {
  if (!check.volume_defined()) return nullptr;
  return mesh_volume(mesh);
}

nlohmann::json mesh_check_json(const MeshCheck& c) {
  const auto& si = c.intersections;
  nlohmann::json first = nlohmann::json::array();
  for (std::size_t k = 0; k < si.pairs.size(); ++k)
    first.push_back({si.pairs[k][0], si.pairs[k][1], intersection_kind_name(si.kinds[k])});
  nlohmann::json kinds = nlohmann::json::object();
  for (int k = 0; k < 4; ++k)
    kinds[intersection_kind_name(static_cast<IntersectionKind>(k))] = si.by_kind[std::size_t(k)];
  const MeshTopology& t = c.topology;
  return {{"self_intersections", c.intersections_checked ? nlohmann::json(si.count) : nullptr},
          {"self_intersecting_triangles", si.faces},
          {"intersection_kinds", kinds},
          {"first_pairs", first},
          {"degenerate_triangles", c.degenerate_triangles},
          {"first_degenerate", c.degenerate},
          {"duplicate_vertices", c.duplicate_vertices},
          {"duplicate_triangles", c.duplicate_triangles},
          {"nonmanifold_edges", t.nonmanifold_edges},
          {"nonmanifold_vertices", t.nonmanifold_vertices},
          {"boundary_edges", t.boundary_edges},
          {"components", t.components},
          {"closed", t.closed},
          {"oriented", t.oriented},
          {"genus", t.genus < 0 ? nlohmann::json(nullptr) : nlohmann::json(t.genus)},
          {"volume_defined", c.volume_defined()}};
}

std::vector<std::string> mesh_check_warnings(const nlohmann::json& c, const std::string& what,
                                             bool split_vertices_expected) {
  std::vector<std::string> w;
  const auto n = [&](const char* key) {
    return c.contains(key) && c[key].is_number() ? c[key].get<std::int64_t>() : 0;
  };
  if (n("self_intersections") > 0) {
    std::string first;
    if (!c["first_pairs"].empty())
      first = fmt::format(" (first: triangles {} and {}, {})", c["first_pairs"][0][0].get<int>(),
                          c["first_pairs"][0][1].get<int>(),
                          c["first_pairs"][0][2].get<std::string>());
    w.push_back(fmt::format("{} intersects itself: {} triangle pairs, {} triangles{}; its enclosed "
                            "volume is undefined",
                            what, n("self_intersections"), n("self_intersecting_triangles"), first));
  }
  if (n("degenerate_triangles") > 0)
    w.push_back(fmt::format("{} has {} degenerate (zero-area) triangles", what,
                            n("degenerate_triangles")));
  if (n("duplicate_vertices") > 0 && !split_vertices_expected)
    w.push_back(fmt::format("{} has {} duplicate vertices (same coordinates, another index)", what,
                            n("duplicate_vertices")));
  if (n("duplicate_triangles") > 0)
    w.push_back(fmt::format("{} has {} duplicate triangles", what, n("duplicate_triangles")));
  if (n("nonmanifold_edges") > 0 || n("nonmanifold_vertices") > 0)
    w.push_back(fmt::format("{} is not manifold: {} non-manifold edges, {} non-manifold vertices",
                            what, n("nonmanifold_edges"), n("nonmanifold_vertices")));
  return w;
}

void warn_mesh_check(const Context& ctx, const MeshCheck& check, const std::string& what) {
  for (const auto& line : mesh_check_warnings(mesh_check_json(check), what)) ctx.warn(line);
}

nlohmann::json slice_view_metrics(const report::SliceView& view, const ImageGeometry& g) {
  const auto vec = [](const Vec3d& v) { return nlohmann::json{v[0], v[1], v[2]}; };
  nlohmann::json panels = nlohmann::json::array();
  for (const auto& p : view.panels)
    panels.push_back(
        {{"orientation", std::string(report::slice_orientation_name(p.plane.orientation))},
         {"x0", p.x0},
         {"y0", p.y0},
         {"width", p.plane.width},
         {"height", p.plane.height},
         {"pixel_mm", p.plane.pixel_mm},
         {"top_left", vec(p.plane.top_left)},
         {"right", vec(p.plane.right)},
         {"down", vec(p.plane.down)}});
  return {{"world_point", vec(view.world_point)},
          {"index", vec(g.world_to_index(view.world_point))},
          {"window", {view.window[0], view.window[1]}},
          {"width", view.image.width},
          {"height", view.image.height},
          {"panels", panels}};
}

} // namespace anatomesh::cli
