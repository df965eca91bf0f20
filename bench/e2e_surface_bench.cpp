// End-to-end iso-surface extraction, one process per run: `anatomesh surface IN OUT --iso 0.5`
// (read + extract + measures + write, wall clock of the whole process) against the same pipeline
// in VTK (vtkMetaImageReader → vtkFlyingEdges3D → vtkXMLPolyDataWriter / vtkPLYWriter, a child
// process of this program), on the 512³ float field of the peers' mesh case (4 Gaussian blobs + a
// Gaussian torus tube, spacing 0.5 mm, iso 0.5; bench/synth_field.hpp), written once as raw
// .mha, .nii and .nrrd. Also the read alone against read(2) of the same file, in the same run:
//   read2_resident: read(2) of the whole file into a buffer that is already faulted in (the file
//                   cache's copy bandwidth, the floor of any reader that copies);
//   read2_fresh:    read(2) into a new huge-page buffer (allocation, first touch, read): the floor
//                   of a reader that returns a new buffer, as read_image must;
//   read_image:     our read_image (header checks, allocation, read);
//   map_image:      our map_image (header checks, mapping of the cached file; no copy); -1 when
//                   the file is not mapped (the NRRD writer's 305-byte header leaves the float
//                   samples unaligned, so the .nrrd input takes read_image's path).
// Every child is a fresh process (nothing is warm but the file cache), and in each iteration ours
// and the peer run back to back, so that load from other work on a shared machine hits both alike.
// Counters: ours_s / vtk_s (medians), ratio = vtk_s / ours_s (> 1: ours faster), and the medians
// of each side's phases (ours from its --json summary).
//
//   build/release/bench/e2e_surface_bench --benchmark_repetitions=1
//   E2E_DIR=/some/dir: where the inputs and outputs go (default /tmp/anatomesh-e2e); the inputs
//   (3 × 512 MiB) are written on the first run and reused.
#include "synth_field.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/image_map.hpp"
#include "bench_support.hpp"

#include <benchmark/benchmark.h>
#include <nlohmann/json.hpp>
#include <vtkFlyingEdges3D.h>
#include <vtkImageData.h>
#include <vtkMetaImageReader.h>
#include <vtkPLYWriter.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkXMLPolyDataWriter.h>

#include <fcntl.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

extern char** environ;

namespace {

namespace fs = std::filesystem;
using anatomesh::Image;
using anatomesh::ImageGeometry;
using clock_type = std::chrono::steady_clock;

double since(clock_type::time_point t0) {
  return std::chrono::duration<double>(clock_type::now() - t0).count();
}

fs::path work_dir() {
  const char* d = std::getenv("E2E_DIR");
  return d && *d ? fs::path(d) : fs::temp_directory_path() / "anatomesh-e2e";
}


/// The inputs, written (uncompressed) when missing.
fs::path input(const std::string& ext) {
  const fs::path dir = work_dir();
  const fs::path p = dir / ("synth512" + ext);
  if (fs::exists(p)) return p;
  fs::create_directories(dir);
  static Image<float> field = anatomesh::bench::synth_field(512);
  anatomesh::write_image(field, p, {.force = true, .compress = false});
  return p;
}

// ---------------------------------------------------------------- child processes

struct Child {
  double wall_s = 0;
  std::string out; ///< its stdout
};

/// Runs argv[0] with `args` (stdout captured, stderr to /dev/null); wall clock from spawn to exit.
Child run_child(const std::vector<std::string>& args) {
  int pipefd[2];
  if (pipe(pipefd) != 0) throw std::runtime_error("pipe");
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, pipefd[1], 1);
  posix_spawn_file_actions_addclose(&fa, pipefd[0]);
  posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  Child c;
  const auto t0 = clock_type::now();
  pid_t pid = 0;
  if (posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ) != 0)
    throw std::runtime_error("cannot start " + args[0]);
  close(pipefd[1]);
  char buf[4096];
  ssize_t k;
  while ((k = read(pipefd[0], buf, sizeof buf)) > 0) c.out.append(buf, static_cast<std::size_t>(k));
  close(pipefd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  c.wall_s = since(t0);
  posix_spawn_file_actions_destroy(&fa);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw std::runtime_error(args[0] + " " + args[1] + " failed");
  return c;
}

std::string self_exe() { return fs::read_symlink("/proc/self/exe").string(); }

/// Child mode --vtk IN OUT NORMALS: the VTK pipeline; prints its phase times as JSON.
int vtk_pipeline(const std::string& in, const std::string& out, bool normals) {
  auto t0 = clock_type::now();
  auto reader = vtkSmartPointer<vtkMetaImageReader>::New();
  reader->SetFileName(in.c_str());
  reader->Update();
  const double read_s = since(t0);
  t0 = clock_type::now();
  auto fe = vtkSmartPointer<vtkFlyingEdges3D>::New();
  fe->SetInputConnection(reader->GetOutputPort());
  fe->SetValue(0, 0.5);
  fe->SetComputeNormals(normals);
  fe->SetComputeGradients(false);
  fe->SetComputeScalars(false);
  fe->Update();
  const double extract_s = since(t0);
  t0 = clock_type::now();
  if (fs::path(out).extension() == ".ply") {
    auto w = vtkSmartPointer<vtkPLYWriter>::New();
    w->SetInputConnection(fe->GetOutputPort());
    w->SetFileName(out.c_str());
    w->SetFileTypeToBinary();
    w->Write();
  } else { // VTK's defaults, as anatomesh's .vtp writer (appended, zlib-compressed)
    auto w = vtkSmartPointer<vtkXMLPolyDataWriter>::New();
    w->SetInputConnection(fe->GetOutputPort());
    w->SetFileName(out.c_str());
    w->Write();
  }
  const double write_s = since(t0);
  std::printf("{\"read\":%.6f,\"compute\":%.6f,\"write\":%.6f,\"triangles\":%lld}\n", read_s, extract_s,
              write_s, static_cast<long long>(fe->GetOutput()->GetNumberOfCells()));
  return 0;
}

/// A buffer of n bytes on 2 MiB-aligned huge pages (first touch not yet done).
char* huge_buffer(std::size_t n) {
  constexpr std::size_t huge = std::size_t{2} << 20;
  const std::size_t len = (n + huge - 1) / huge * huge;
  void* p = mmap(nullptr, len + huge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) throw std::runtime_error("mmap");
  char* b = reinterpret_cast<char*>((reinterpret_cast<std::uintptr_t>(p) + huge - 1) & ~(huge - 1));
  madvise(b, len, MADV_HUGEPAGE);
  return b;
}

void read_all(int fd, char* b, std::size_t n) {
  std::size_t got = 0;
  while (got < n) {
    const ssize_t k = pread(fd, b + got, n - got, static_cast<off_t>(got));
    if (k <= 0) throw std::runtime_error("read");
    got += static_cast<std::size_t>(k);
  }
}

/// Child mode --read MODE FILE: one way of reading FILE; prints the seconds it took.
int read_child(const std::string& mode, const std::string& file) {
  double s = 0;
  if (mode == "read2_resident" || mode == "read2_fresh") {
    const int fd = open(file.c_str(), O_RDONLY);
    struct stat st {};
    fstat(fd, &st);
    const auto n = static_cast<std::size_t>(st.st_size);
    auto t0 = clock_type::now();
    char* b = huge_buffer(n);
    // First touch before the read (faulting the pages inside read(2) is much slower here).
    for (std::size_t i = 0; i < n; i += 4096) b[i] = 0;
    if (mode == "read2_resident") t0 = clock_type::now();
    read_all(fd, b, n);
    s = since(t0);
    benchmark::DoNotOptimize(b[n / 2]);
    close(fd);
  } else if (mode == "read_image") {
    const auto t0 = clock_type::now();
    const anatomesh::AnyImage im = anatomesh::read_image(file);
    s = since(t0);
    benchmark::DoNotOptimize(&im);
  } else {
    const auto t0 = clock_type::now();
    const auto m = anatomesh::map_image(file);
    s = m ? since(t0) : -1; // -1: not mapped (read_image's path)
  }
  std::printf("%.6f\n", s);
  return 0;
}

// ---------------------------------------------------------------- benchmarks

double phase(const std::string& json, const char* key) {
  const auto j = nlohmann::json::parse(json);
  return j.contains("seconds") ? j["seconds"][key].get<double>() : j[key].get<double>();
}

/// Ours (the CLI) then VTK, each a fresh process, per iteration.
void e2e(benchmark::State& state, const std::string& out_ext, bool normals) {
  const fs::path in = input(".mha");
  const std::string ours_out = (work_dir() / ("ours" + out_ext)).string();
  const std::string vtk_out = (work_dir() / ("vtk" + out_ext)).string();
  std::vector<std::string> ours_args = {ANATOMESH_CLI_PATH, "surface", in.string(), ours_out,
                                        "--iso", "0.5", "--json", "--quiet", "--force"};
  if (!normals) ours_args.emplace_back("--no-normals");
  const std::vector<std::string> vtk_args = {self_exe(), "--vtk", in.string(), vtk_out,
                                             normals ? "1" : "0"};
  std::map<std::string, std::vector<double>> t;
  for (auto _ : state) {
    const Child o = run_child(ours_args);
    const Child v = run_child(vtk_args);
    t["ours_s"].push_back(o.wall_s);
    t["vtk_s"].push_back(v.wall_s);
    for (const char* k : {"read", "compute", "write"}) {
      t[std::string("ours_") + k].push_back(phase(o.out, k));
      t[std::string("vtk_") + k].push_back(phase(v.out, k));
    }
    t["ours_triangles"].push_back(nlohmann::json::parse(o.out)["metrics"]["triangles"].get<double>());
    t["vtk_triangles"].push_back(nlohmann::json::parse(v.out)["triangles"].get<double>());
    state.SetIterationTime(o.wall_s + v.wall_s);
  }
  using anatomesh::bench::median;
  for (const auto& [k, v] : t) state.counters[k] = median(v);
  state.counters["ratio"] = median(t["vtk_s"]) / median(t["ours_s"]);
}

/// The read ways of read_child, interleaved per iteration.
void read_vs_read2(benchmark::State& state, const std::string& ext) {
  const fs::path in = input(ext);
  const char* modes[] = {"read2_resident", "read2_fresh", "read_image", "map_image"};
  std::map<std::string, std::vector<double>> t;
  for (const char* m : modes) run_child({self_exe(), "--read", m, in.string()}); // warm cache
  for (auto _ : state) {
    double sum = 0;
    for (const char* m : modes) {
      const double s = std::stod(run_child({self_exe(), "--read", m, in.string()}).out);
      t[m].push_back(s);
      sum += s;
    }
    state.SetIterationTime(sum);
  }
  using anatomesh::bench::median;
  for (const auto& [k, v] : t) state.counters[k + "_s"] = median(v);
  const double bytes = static_cast<double>(fs::file_size(in));
  state.counters["read2_resident_GBps"] = bytes / 1e9 / median(t["read2_resident"]);
  state.counters["read_image_vs_resident"] = median(t["read_image"]) / median(t["read2_resident"]);
  state.counters["read_image_vs_fresh"] = median(t["read_image"]) / median(t["read2_fresh"]);
  state.counters["map_image_vs_resident"] = median(t["map_image"]) / median(t["read2_resident"]);
}

void register_all() {
  for (const char* ext : {".mha", ".nii", ".nrrd"})
    benchmark::RegisterBenchmark((std::string("read/synth512") + ext).c_str(),
                                 [=](benchmark::State& s) { read_vs_read2(s, ext); })
        ->Unit(benchmark::kMillisecond)
        ->UseManualTime()
        ->Iterations(5);
  for (const char* ext : {".ply", ".vtp"})
    for (bool normals : {true, false})
      benchmark::RegisterBenchmark(
          (std::string("e2e/synth512.mha->") + (ext + 1) + (normals ? "/normals" : "/plain")).c_str(),
          [=](benchmark::State& s) { e2e(s, ext, normals); })
          ->Unit(benchmark::kMillisecond)
          ->UseManualTime()
          ->Iterations(5);
}

/// Prints the ratios at the end.
class RatioReporter : public benchmark::ConsoleReporter {
public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs)
      if (!r.error_occurred) rows_.push_back({r.run_name.str(), r.counters});
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    std::printf("\nend to end (wall clock of one process; vtk ÷ ours, > 1: ours faster):\n");
    for (const auto& [name, c] : rows_)
      if (c.count("ratio"))
        std::printf("  %-32s ours %6.3f s  vtk %6.3f s  ratio %5.2fx   ours read/compute/write "
                    "%.3f/%.3f/%.3f  vtk %.3f/%.3f/%.3f\n",
                    name.c_str(), double(c.at("ours_s")), double(c.at("vtk_s")), double(c.at("ratio")),
                    double(c.at("ours_read")), double(c.at("ours_compute")), double(c.at("ours_write")),
                    double(c.at("vtk_read")), double(c.at("vtk_compute")), double(c.at("vtk_write")));
    std::printf("\nread (seconds; read_image ÷ read(2), < 2 is the goal):\n");
    for (const auto& [name, c] : rows_)
      if (c.count("read_image_vs_resident"))
        std::printf("  %-22s read2 resident %.3f (%.1f GB/s)  read2 fresh %.3f  read_image %.3f "
                    "(x%.2f resident, x%.2f fresh)  map_image %.3f\n",
                    name.c_str(), double(c.at("read2_resident_s")), double(c.at("read2_resident_GBps")),
                    double(c.at("read2_fresh_s")), double(c.at("read_image_s")),
                    double(c.at("read_image_vs_resident")), double(c.at("read_image_vs_fresh")),
                    double(c.at("map_image_s")));
  }

private:
  std::vector<std::pair<std::string, benchmark::UserCounters>> rows_;
};

} // namespace

int main(int argc, char** argv) {
  try {
    if (argc == 5 && std::string(argv[1]) == "--vtk") return vtk_pipeline(argv[2], argv[3], std::string(argv[4]) == "1");
    if (argc == 4 && std::string(argv[1]) == "--read") return read_child(argv[2], argv[3]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  benchmark::Initialize(&argc, argv);
  register_all();
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
