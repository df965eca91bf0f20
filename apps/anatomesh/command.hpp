#pragma once
/// \file
/// The command framework of the `anatomesh` CLI (MRtrix3-style declarative commands on CLI11).
///
/// Every command lives in one file `apps/anatomesh/commands/<name>.cpp` and registers itself with
/// a static `Registrar`: name, synopsis, description, examples, references, and a factory for a
/// `Command` object whose members hold the parsed options. `main.cpp` builds one CLI11 subcommand
/// per registered command, adds the standard options (--force --quiet --verbose --threads --json
/// --version --help), parses, applies `--threads`, and calls `run(ctx)` inside one try block that
/// turns every exception into `anatomesh: error: <message>` on stderr and exit code 1. CLI11
/// parse errors exit with 2; --help and --version with 0. No CMake edit is needed: the app globs
/// `commands/*.cpp`.
///
/// Conventions a command follows:
///   - results to stdout (human text, or with --json exactly one JSON object from `ctx.finish`),
///     logs and progress to stderr (`ctx.info`, `ctx.verbose`, `ctx.warn`, `ctx.progress()`);
///   - time its phases with `auto t = ctx.time(Phase::read);` (scoped, accumulating), so that the
///     --json summary carries "seconds": {"read", "compute", "write"} and "threads";
///   - check outputs before computing (`ctx.check_output(path)`: refuses an existing file without
///     --force; `ctx.check_output_with_sidecar(path)` for an output with a sidecar;
///     `ctx.check_image_output` / `check_mesh_output` to check the format too), write them
///     atomically (the io writers do; pass `.force = ctx.force()`), and write a
///     provenance sidecar `<output>.json` with `ctx.write_sidecar(...)`;
///   - throw anatomesh::ParameterError / InputError / ... with a one-line message naming the
///     parameter (and its range) or the file. Never print the error yourself.
///
/// Adding a command — a complete example (`apps/anatomesh/commands/hello.cpp`):
/// \code
///   #include "command.hpp"
///   #include "anatomesh/io/image_io.hpp"
///
///   namespace anatomesh::cli {
///   namespace {
///   class Hello final : public Command {
///   public:
///     void add_options(CLI::App& app) override {
///       app.add_option("IMAGE", input_, "input image")->required();
///       app.add_option("--times", times_, "repetitions (1..10)")->check(CLI::Range(1, 10));
///     }
///     void run(Context& ctx) override {
///       AnyImage img;
///       { auto t = ctx.time(Phase::read); img = read_image(input_); }
///       nlohmann::json j = ctx.summary();   // has "command", "seconds", "threads", ...
///       j["voxels"] = geometry(img).voxel_count();
///       if (!ctx.json()) std::cout << "voxels: " << j["voxels"] << "\n";
///       ctx.finish(j);                      // prints j on stdout when --json
///     }
///   private:
///     std::string input_;
///     int times_ = 1;
///   };
///   const Registrar reg{{
///       .name = "hello",
///       .synopsis = "count the voxels of an image",
///       .description = "Longer text shown by --help.",
///       .examples = {"anatomesh hello t1.nii.gz --json"},
///       .references = {},
///       .make = [] { return std::make_unique<Hello>(); },
///   }};
///   } // namespace
///   } // namespace anatomesh::cli
/// \endcode

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/io/provenance.hpp"
#include "anatomesh/mesh/measures.hpp"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <array>
#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace anatomesh::report {
struct SliceView;
}
namespace anatomesh {
struct MeshCheck; // anatomesh/mesh/mesh_check.hpp
}

namespace anatomesh::cli {

/// The standard options every command has (filled by main before `run`).
struct StandardOptions {
  bool force = false;   ///< --force: overwrite existing outputs
  bool quiet = false;   ///< --quiet: no logs, no progress (errors still printed)
  bool verbose = false; ///< --verbose: extra logs on stderr
  bool json = false;    ///< --json: one JSON summary object on stdout
  int threads = -1;     ///< --threads N: 0 = serial; -1 (not given) = all cores
};

/// The timed phases of a command, reported as "seconds": {"read", "compute", "write"}.
enum class Phase { read = 0, compute = 1, write = 2 };

class Context;

/// Progress renderer on stderr, rate-limited (ProgressThrottle): nothing for a stage shorter than
/// a second, then a redrawn bar at most twice a second when stderr is a terminal, or a plain line
/// "stage: 40%" at most every 5 s otherwise (and the stage's 100% once something was shown);
/// nothing with --quiet. SIGINT cancels it.
class CliProgress final : public Progress {
public:
  CliProgress(bool quiet, bool tty);
  ~CliProgress() override;
  /// Ends the current bar line (terminal mode) so that later output starts on a fresh line.
  void finish_line();

protected:
  void on_progress(double fraction, const std::string& stage) override;

private:
  bool quiet_, tty_;
  bool line_open_ = false;
  ProgressThrottle throttle_;
  std::string last_stage_;
};

/// What a command sees while running: standard options, timers, logging, progress, outputs.
class Context {
public:
  Context(std::string command, StandardOptions options, std::string command_line);
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  const std::string& command() const { return command_; }
  const StandardOptions& options() const { return options_; }
  bool force() const { return options_.force; }
  bool json() const { return options_.json; }
  bool quiet() const { return options_.quiet; }
  /// The command line as typed (arguments shell-quoted where needed), for provenance.
  const std::string& command_line() const { return command_line_; }

  /// Scoped timer: adds the seconds between construction and destruction to `phase`.
  class ScopedTimer {
  public:
    ScopedTimer(Context& c, Phase p) : ctx_(c), phase_(p), t0_(std::chrono::steady_clock::now()) {}
    ~ScopedTimer();
    ScopedTimer(const ScopedTimer&) = delete;
    ScopedTimer& operator=(const ScopedTimer&) = delete;

  private:
    Context& ctx_;
    Phase phase_;
    std::chrono::steady_clock::time_point t0_;
  };
  [[nodiscard]] ScopedTimer time(Phase p) { return ScopedTimer(*this, p); }
  /// Accumulated seconds of `p`.
  double seconds(Phase p) const { return seconds_[static_cast<std::size_t>(p)]; }

  /// The base of every --json summary: {"command", "version", "threads", "seconds": {...}}.
  /// "seconds" is refreshed by `finish`, so call `summary()` whenever convenient.
  nlohmann::json summary() const;
  /// `summary()` plus what every one-input, one-output command reports: "input", "output",
  /// "parameters", "metrics" and "sidecar" (`<output>.json`, as `write_sidecar` writes it).
  nlohmann::json output_summary(const std::string& input, const std::string& output,
                                const nlohmann::json& parameters,
                                const nlohmann::json& metrics) const;
  /// Prints `j` (with "seconds" and "threads" updated) as one line of JSON on stdout when --json.
  void finish(nlohmann::json j) const;

  /// Log lines on stderr: `info` unless --quiet, `verbose` only with --verbose,
  /// `warn` ("anatomesh: warning: ...") unless --quiet.
  void info(const std::string& msg) const;
  void verbose(const std::string& msg) const;
  void warn(const std::string& msg) const;

  /// The progress sink for library calls (renders on stderr; cancelled by SIGINT).
  CliProgress& progress() { return progress_; }

  /// Refuses (IoError) an output whose folder is missing, or which exists without --force, and
  /// (ParameterError) one that names the same file as an output checked before (two options
  /// given one name: the second write would fail or replace the first after all the work).
  /// Call for every output before the expensive work.
  void check_output(const std::filesystem::path& path) const;
  /// check_output for `path` and for its provenance sidecar `<path>.json`: the sidecar is
  /// written after the output, so an existing one must stop the command before either exists.
  void check_output_with_sidecar(const std::filesystem::path& path) const;
  /// check_output (with `sidecar`, check_output_with_sidecar) and the extension's format, as
  /// write_image / write_mesh would refuse it: for a command with several outputs, so that a
  /// later one cannot fail on its name after an earlier one was written.
  void check_image_output(const std::filesystem::path& path, bool sidecar = false) const;
  void check_mesh_output(const std::filesystem::path& path, bool sidecar = false) const;

  /// Writes the provenance sidecar `<output>.json` (command line, version, input SHA-256,
  /// parameters, coordinate system, metrics); honours --force.
  void write_sidecar(const std::filesystem::path& output,
                     const std::vector<std::filesystem::path>& inputs,
                     const nlohmann::json& parameters, const nlohmann::json& metrics,
                     const std::string& coordinate_system = "LPS") const;

private:
  friend class ScopedTimer;
  std::string command_;
  StandardOptions options_;
  std::string command_line_;
  std::array<double, 3> seconds_{0, 0, 0};
  CliProgress progress_;
  mutable std::vector<std::filesystem::path> outputs_; ///< checked so far (absolute, normal)
};

/// A command: its members hold the parsed arguments; `add_options` binds them, `run` does the work.
class Command {
public:
  virtual ~Command() = default;
  /// Declares positional arguments and options on `app` (the standard ones are already there).
  virtual void add_options(CLI::App& app) = 0;
  /// Runs the command. Throw on failure (exit 1); return normally for success (exit 0).
  virtual void run(Context& ctx) = 0;
};

/// The declaration of one command, shown by `--help`.
struct CommandInfo {
  std::string name;        ///< the subcommand word, e.g. "info"
  std::string synopsis;    ///< one line
  std::string description; ///< paragraphs for --help
  std::vector<std::string> examples;   ///< full command lines
  std::vector<std::string> references; ///< papers / standards the command implements
  std::function<std::unique_ptr<Command>()> make;
};

/// All registered commands, sorted by name.
std::vector<const CommandInfo*> registered_commands();

/// Registers a command at static-initialisation time: `const Registrar reg{{...}};`.
struct Registrar {
  explicit Registrar(CommandInfo info);
};

/// Parses "a,b,c" into exactly `n` finite numbers; throws ParameterError naming `what`.
std::vector<double> parse_numbers(const std::string& text, std::size_t n, const std::string& what);

/// Throws InputError naming `path` when `image` has NaN or infinite samples, for the commands
/// whose filters, forces or interpolation would spread them or lose them silently; `what` names
/// the step that needs finite intensities ("filter gaussian"). Integer images pass at once.
void require_finite(const AnyImage& image, const std::string& path, const std::string& what);
void require_finite(const Image<float>& image, const std::string& path, const std::string& what);

/// Adds `--assume-ras` to a command that reads meshes: a mesh file that does not say which
/// coordinate system it uses is then read as RAS (3D Slicer's convention; older Slicer versions
/// wrote STL and OBJ files without saying so) instead of LPS. A file that says wins.
void add_assume_ras_flag(CLI::App& app, bool& flag);
/// The mesh read options of `--assume-ras`.
MeshReadOptions mesh_read_options(bool assume_ras);

/// Adds `--allow-external-data` to a command that reads images: a MetaImage or NRRD header may
/// then name its data file by an absolute path or through `..` (refused by default, since a
/// header could otherwise make the command read any file on the machine).
void add_allow_external_data_flag(CLI::App& app, bool& flag);
/// The image read options of `--allow-external-data` (everything else at its default).
ImageReadOptions image_read_options(bool allow_external_data);

/// A CLI11 check that a number lies in [lo, hi], whose message prints the bounds and the value
/// in their shortest form ("must be in [0, 1000], got -1"; CLI::Range prints doubles with six
/// decimals, and its open-ended checks print the largest double in full).
CLI::Validator real_range(double lo, double hi);

/// What a slice picture (slices, overlay) reports in its summary and sidecar: the world point
/// and its index in `g`, the grey window, the picture's size and each panel's placement
/// (pixel offset, size, pixel_mm, world top-left corner and pixel axes), so that a pixel can
/// be mapped back to world coordinates.
nlohmann::json slice_view_metrics(const report::SliceView& view, const ImageGeometry& g);

/// The slice pictures' `--world X,Y,Z` (LPS mm): parsed, with one warning when the point lies
/// outside the grid `g` of `image` (the panels through it are then partly black).
Vec3d parse_world_point(const Context& ctx, const std::string& text, const ImageGeometry& g,
                        const std::string& image);

/// A surface's enclosed volume for a summary (`volume_mm3`): the divergence theorem's sum in mm³
/// where the mesh is closed and oriented (`topo` is its topology), null otherwise: over an open
/// surface the sum depends on where the origin lies.
nlohmann::json enclosed_volume(const TriMesh& mesh, const MeshTopology& topo);
/// "V mm3" (or another spelling of the unit), or "undefined" for a null enclosed_volume.
std::string volume_text(const nlohmann::json& volume_mm3, std::string_view unit = "mm3");

// ---- mesh checks (mesh_check.hpp) for every command that writes or inspects a mesh ----------
/// `check_mesh` with the listing the summaries show (the first 20 pairs and degenerate faces).
MeshCheck mesh_check(const TriMesh& mesh);
/// The enclosed volume given a full check: null also when the mesh intersects itself (the
/// divergence theorem's sum then counts the overlap twice or cancels it).
nlohmann::json enclosed_volume(const TriMesh& mesh, const MeshCheck& check);
/// The check as a summary object: "self_intersections" (pairs), "self_intersecting_triangles",
/// "intersection_kinds" {crossing, coplanar_overlap, fold, via_vertex}, "first_pairs"
/// [[i, j, kind], ...] (sorted, at most 20), "degenerate_triangles", "first_degenerate",
/// "duplicate_vertices", "duplicate_triangles", "nonmanifold_edges", "nonmanifold_vertices",
/// "boundary_edges", "components", "closed", "oriented", "genus" (null when undefined),
/// "volume_defined".
nlohmann::json mesh_check_json(const MeshCheck& check);
/// One warning line per defect the check found, naming `what` (the file or "the surface").
void warn_mesh_check(const Context& ctx, const MeshCheck& check, const std::string& what);
/// The warning text of `warn_mesh_check` for a summary made by mesh_check_json.
/// With `split_vertices_expected` (per-label block surfaces, which duplicate a vertex where the
/// label touches itself along a voxel edge or at a corner), duplicate vertices are not warned of.
std::vector<std::string> mesh_check_warnings(const nlohmann::json& check, const std::string& what,
                                             bool split_vertices_expected = false);

/// Runs the CLI (what main does): returns the process exit code.
int run_main(int argc, char** argv);

} // namespace anatomesh::cli
