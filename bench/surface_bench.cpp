// Iso-surface extraction: our MC33 marching cubes against vtkFlyingEdges3D and vtkMarchingCubes
// in the same run, on the smooth benchmark field of ../shared/peers/mesh/make_inputs.py (4
// Gaussian blobs + a Gaussian torus tube, iso 0.5) at 256³ and 512³, and on the real MR of the
// ITK examples (iso 50.5), with 1 and 2 threads. Each benchmark reports triangles; the ratios
// ours/peer are printed at the end of the run (medians over the repetitions).
//
//   build/release/bench/surface_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
//   SURFACE_BENCH_512=0 to skip the 512³ field (it needs ~2.5 GB).
//   paired/…: ours then vtkFlyingEdges3D in every iteration (interleaved, so that load from other
//   work on a shared machine hits both alike); counters ratio (wall) and cpu_ratio (process CPU
//   time, the steadier figure for one thread), peer ÷ ours.
//   surface_bench --memory: peak memory instead of time. Each (method, field) runs once in a
//   fresh child process; the growth of the peak resident set (getrusage ru_maxrss) from after the
//   input is loaded to after the extraction is printed next to the size of the output arrays.
#include "synth_field.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "bench_support.hpp"
#include "support/itk_bridge.hpp"

#include <benchmark/benchmark.h>
#include <itkImageFileReader.h>
#include <itkNiftiImageIOFactory.h>
#include <vtkFloatArray.h>
#include <vtkFlyingEdges3D.h>
#include <vtkImageData.h>
#include <vtkMarchingCubes.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

// vtkSMPTools.h of VTK 9.1 does not compile as C++20 (template-id constructors); only its
// static Initialize(int) is needed, declared here as in that header.
class vtkSMPTools {
public:
  static void Initialize(int num_threads);
};

namespace {

using anatomesh::Image;
using anatomesh::ImageGeometry;


Image<float> brain_mr() {
  const std::filesystem::path path =
      "/usr/share/doc/insighttoolkit5-examples/examples/Data/KmeansTest_T1UCharRaw.nii.gz";
  if (!std::filesystem::exists(path)) return {};
  itk::NiftiImageIOFactory::RegisterOneFactory();
  using ItkImage = itk::Image<float, 3>;
  auto reader = itk::ImageFileReader<ItkImage>::New();
  reader->SetFileName(path.string());
  reader->Update();
  Image<float> img = anatomesh::test::from_itk<float, 3>(reader->GetOutput());
  ImageGeometry g = img.geometry();
  g.direction = anatomesh::Mat3d::Identity(); // VTK filters ignore direction: same work for both
  img.set_geometry(g);
  return img;
}

struct Input {
  Image<float> image;
  float iso = 0;
  vtkSmartPointer<vtkImageData> vtk;
};

Input& input(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Input>> cache;
  auto& slot = cache[name];
  if (slot) return *slot;
  slot = std::make_unique<Input>();
  if (name == "mr") {
    slot->image = brain_mr();
    slot->iso = 50.5f;
  } else {
    slot->image = anatomesh::bench::synth_field(name == "512" ? 512 : 256);
    slot->iso = 0.5f;
  }
  if (slot->image.empty()) return *slot;
  const auto& g = slot->image.geometry();
  slot->vtk = vtkSmartPointer<vtkImageData>::New();
  slot->vtk->SetDimensions(int(g.size[0]), int(g.size[1]), int(g.size[2]));
  slot->vtk->SetSpacing(g.spacing[0], g.spacing[1], g.spacing[2]);
  slot->vtk->SetOrigin(g.origin[0], g.origin[1], g.origin[2]);
  auto arr = vtkSmartPointer<vtkFloatArray>::New();
  arr->SetArray(slot->image.data(), slot->image.count(), 1);
  slot->vtk->GetPointData()->SetScalars(arr);
  return *slot;
}

bool skip(benchmark::State& state, const Input& in) {
  if (in.image.empty()) {
    state.SkipWithError("input missing");
    return true;
  }
  return false;
}

/// One vtkFlyingEdges3D extraction of `in` (no scalars); returns the triangle count.
std::size_t run_flying_edges(const Input& in, bool normals) {
  auto fe = vtkSmartPointer<vtkFlyingEdges3D>::New();
  fe->SetInputData(in.vtk);
  fe->SetValue(0, in.iso);
  fe->SetComputeNormals(normals);
  fe->SetComputeScalars(false);
  fe->Update();
  return std::size_t(fe->GetOutput()->GetNumberOfCells());
}

void ours(benchmark::State& state, const std::string& name, int threads, bool normals) {
  Input& in = input(name);
  if (skip(state, in)) return;
  anatomesh::set_threads(threads);
  std::size_t tris = 0;
  for (auto _ : state) {
    auto mesh = anatomesh::marching_cubes(in.image.cview(), in.iso,
                                          {.compute_normals = normals, .slab_layers = 8});
    tris = mesh.triangle_count();
    benchmark::DoNotOptimize(mesh.points.data());
  }
  state.counters["triangles"] = double(tris);
  anatomesh::set_threads(0);
}

void vtk_fe(benchmark::State& state, const std::string& name, int threads, bool normals) {
  Input& in = input(name);
  if (skip(state, in)) return;
  vtkSMPTools::Initialize(threads);
  std::size_t tris = 0;
  for (auto _ : state) tris = run_flying_edges(in, normals);
  state.counters["triangles"] = double(tris);
}

/// Ours and vtkFlyingEdges3D interleaved in each iteration (bench::paired), same thread count.
void paired_fe(benchmark::State& state, const std::string& name, int threads, bool normals) {
  Input& in = input(name);
  if (skip(state, in)) return;
  anatomesh::bench::threads(threads);
  vtkSMPTools::Initialize(threads);
  std::size_t ours_tris = 0, fe_tris = 0;
  anatomesh::bench::paired(
      state,
      [&] {
        auto mesh = anatomesh::marching_cubes(in.image.cview(), in.iso,
                                              {.compute_normals = normals, .slab_layers = 8});
        ours_tris = mesh.triangle_count();
        benchmark::DoNotOptimize(mesh.points.data());
      },
      [&] { fe_tris = run_flying_edges(in, normals); });
  state.counters["triangles"] = double(ours_tris);
  state.counters["fe_triangles"] = double(fe_tris);
  anatomesh::bench::threads(0);
}

/// Voxels above iso, counted in chunks of 1 Mi samples in parallel: one read of the whole input,
/// the least that any extraction must do, so its 2-thread speed-up bounds ours from above on a
/// machine whose memory bandwidth does not double with the second core.
std::size_t stream_count(const Input& in) {
  const float* v = in.image.data();
  const float iso = in.iso;
  const auto counts = anatomesh::parallel_map_chunks<std::size_t>(
      0, in.image.count(), std::int64_t{1} << 20, [&](std::int64_t b, std::int64_t e) {
        std::size_t c0 = 0, c1 = 0, c2 = 0, c3 = 0;
        std::int64_t i = b;
        for (; i + 4 <= e; i += 4) {
          c0 += v[i] > iso;
          c1 += v[i + 1] > iso;
          c2 += v[i + 2] > iso;
          c3 += v[i + 3] > iso;
        }
        for (; i < e; ++i) c0 += v[i] > iso;
        return c0 + c1 + c2 + c3;
      });
  std::size_t n = 0;
  for (std::size_t c : counts) n += c;
  return n;
}

/// Our 2-thread speed-up measured robustly: every iteration runs ours on 1 thread, then on 2,
/// then the input stream (stream_count) on 1 and on 2, then two single-threaded extractions of
/// the same input at once on two std::threads (copies), so that slow drifts of this shared
/// machine hit all alike; reports the medians and their ratios.
///
/// The copies (bench::two_copies) bound what any 2-thread extraction can gain on this machine:
/// copies_ceiling and copies_static as two_copies explains. On the 2-vCPU test machine the two
/// vCPUs run the copies at different speeds (one near the single-thread time, the other up to
/// ~40 % slower: their shared last-level cache), so the ceiling there is well below 2.
void thread_speedup(benchmark::State& state, const std::string& name) {
  Input& in = input(name);
  if (skip(state, in)) return;
  using clock = std::chrono::steady_clock;
  std::vector<double> o1, o2, o2w, s1, s2, ceil_bal, ceil_static;
  std::size_t tris = 0, above = 0;
  auto timed = [](auto&& f) {
    const auto t0 = clock::now();
    f();
    return std::chrono::duration<double>(clock::now() - t0).count();
  };
  auto extract_one = [&] { // returns the triangle count (callable from two threads at once)
    auto mesh = anatomesh::marching_cubes(in.image.cview(), in.iso,
                                          {.compute_normals = false, .slab_layers = 8});
    benchmark::DoNotOptimize(mesh.points.data());
    return mesh.triangle_count();
  };
  auto extract = [&] { tris = extract_one(); };
  for (auto _ : state) {
    anatomesh::set_threads(1);
    o1.push_back(timed(extract));
    s1.push_back(timed([&] { above = stream_count(in); }));
    anatomesh::set_threads(2);
    o2w.push_back(timed(extract));
    o2.push_back(timed(extract));
    s2.push_back(timed([&] { above = stream_count(in); }));
    const anatomesh::bench::Copies c = anatomesh::bench::two_copies(o1.back(), [&](auto&& start) {
      start();
      return timed([&] { extract_one(); });
    });
    ceil_bal.push_back(c.ceiling);
    ceil_static.push_back(c.fixed);
    state.SetIterationTime(o1.back() + o2.back() + s1.back() + s2.back() + c.slower_s);
  }
  anatomesh::set_threads(0);
  using anatomesh::bench::median;
  state.counters["ours_1t_ms"] = 1e3 * median(o1);
  state.counters["ours_2t_ms"] = 1e3 * median(o2);
  state.counters["ours_2t_first_ms"] = 1e3 * median(o2w);
  state.counters["speedup"] = median(o1) / median(o2);
  state.counters["stream_1t_ms"] = 1e3 * median(s1);
  state.counters["stream_2t_ms"] = 1e3 * median(s2);
  state.counters["stream_speedup"] = median(s1) / median(s2);
  state.counters["copies_ceiling"] = median(ceil_bal);
  state.counters["copies_static"] = median(ceil_static);
  state.counters["triangles"] = double(tris);
  benchmark::DoNotOptimize(above);
}

void vtk_mc(benchmark::State& state, const std::string& name, bool normals) {
  Input& in = input(name);
  if (skip(state, in)) return;
  std::size_t tris = 0;
  for (auto _ : state) {
    auto mc = vtkSmartPointer<vtkMarchingCubes>::New();
    mc->SetInputData(in.vtk);
    mc->SetValue(0, in.iso);
    mc->SetComputeNormals(normals);
    mc->SetComputeScalars(false);
    mc->Update();
    tris = std::size_t(mc->GetOutput()->GetNumberOfCells());
  }
  state.counters["triangles"] = double(tris);
}

void register_all() {
  std::vector<std::string> fields = {"256", "mr"};
  const char* big = std::getenv("SURFACE_BENCH_512");
  if (!big || std::string(big) != "0") fields.insert(fields.begin() + 1, "512");
  for (const auto& f : fields) {
    benchmark::RegisterBenchmark(("threads_speedup/" + f + "/plain").c_str(),
                                 [=](benchmark::State& s) { thread_speedup(s, f); })
        ->Unit(benchmark::kMillisecond)
        ->UseManualTime()
        ->Iterations(15);
    for (bool normals : {false, true}) {
      const std::string suffix = f + (normals ? "/normals" : "/plain");
      for (int t : {1, 2}) {
        benchmark::RegisterBenchmark(("ours_mc33/" + suffix + "/threads:" + std::to_string(t)).c_str(),
                                     [=](benchmark::State& s) { ours(s, f, t, normals); })
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
        benchmark::RegisterBenchmark(("vtkFlyingEdges3D/" + suffix + "/threads:" + std::to_string(t)).c_str(),
                                     [=](benchmark::State& s) { vtk_fe(s, f, t, normals); })
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
      }
      for (int t : {1, 2})
        benchmark::RegisterBenchmark(("paired_vs_fe/" + suffix + "/threads:" + std::to_string(t)).c_str(),
                                     [=](benchmark::State& s) { paired_fe(s, f, t, normals); })
            ->Unit(benchmark::kMillisecond)
            ->UseManualTime();
      benchmark::RegisterBenchmark(("vtkMarchingCubes/" + suffix + "/threads:1").c_str(),
                                   [=](benchmark::State& s) { vtk_mc(s, f, normals); })
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
    }
  }
}

/// Collects per-benchmark median real times and prints ours/peer ratios at the end.
class RatioReporter : public benchmark::ConsoleReporter {
public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.error_occurred) continue;
      const bool agg = r.run_type == Run::RT_Aggregate;
      if (agg && r.aggregate_name != "median") continue;
      std::string name = r.run_name.str();
      times_[name] = r.GetAdjustedRealTime();
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    std::printf("\nratios (peer time / our time; > 1 means ours is faster):\n");
    for (const auto& [name, t] : times_) {
      if (name.rfind("ours_mc33/", 0) != 0) continue;
      const std::string rest = name.substr(std::string("ours_mc33/").size());
      for (const char* peer : {"vtkFlyingEdges3D/", "vtkMarchingCubes/"}) {
        auto it = times_.find(peer + rest);
        if (it != times_.end())
          std::printf("  %-40s %-18s %6.2fx\n", rest.c_str(), peer, it->second / t);
      }
      const auto two = rest.find("threads:1");
      if (two != std::string::npos) {
        std::string r2 = rest;
        r2.replace(two, 9, "threads:2");
        auto it = times_.find("ours_mc33/" + r2);
        if (it != times_.end())
          std::printf("  %-40s %-18s %6.2fx\n", rest.c_str(), "ours 2-thread speed-up", t / it->second);
      }
    }
  }

private:
  std::map<std::string, double> times_;
};

} // namespace

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) / 1024.0; // kB on Linux
}

/// One peak-memory measurement (run in a child process).
void measure_memory(const std::string& method, const std::string& field, bool normals) {
  Input& in = input(field);
  if (in.image.empty()) {
    std::printf("  %-18s %-4s input missing\n", method.c_str(), field.c_str());
    return;
  }
  const double input_mb = double(in.image.count()) * 4 / 1048576.0;
  const double before = peak_rss_mb();
  double out_mb = 0;
  std::size_t tris = 0;
  if (method == "ours_mc33" || method == "ours_mc33_t2") {
    anatomesh::set_threads(method == "ours_mc33" ? 1 : 2);
    const auto mesh = anatomesh::marching_cubes(in.image.cview(), in.iso, {.compute_normals = normals});
    tris = mesh.triangle_count();
    out_mb = (double(mesh.points.size()) * (24 + (normals ? 12 : 0)) + double(tris) * 12) / 1048576.0;
  } else {
    vtkSMPTools::Initialize(1);
    vtkPolyData* out = nullptr;
    auto fe = vtkSmartPointer<vtkFlyingEdges3D>::New();
    auto mc = vtkSmartPointer<vtkMarchingCubes>::New();
    if (method == "vtkFlyingEdges3D") {
      fe->SetInputData(in.vtk);
      fe->SetValue(0, in.iso);
      fe->SetComputeNormals(normals);
      fe->SetComputeScalars(false);
      fe->Update();
      out = fe->GetOutput();
    } else {
      mc->SetInputData(in.vtk);
      mc->SetValue(0, in.iso);
      mc->SetComputeNormals(normals);
      mc->SetComputeScalars(false);
      mc->Update();
      out = mc->GetOutput();
    }
    tris = std::size_t(out->GetNumberOfCells());
    out_mb = double(out->GetActualMemorySize()) / 1024.0;
  }
  const double slice_mb = double(in.image.geometry().size[0] * in.image.geometry().size[1]) * 4 /
                          1048576.0;
  std::printf("  %-18s %-4s %-7s input %7.1f MB  output %6.1f MB  peak growth %7.1f MB "
              "(= output + %5.1f slices)  %zu triangles\n",
              method.c_str(), field.c_str(), normals ? "normals" : "plain", input_mb, out_mb,
              peak_rss_mb() - before, (peak_rss_mb() - before - out_mb) / slice_mb, tris);
}

int memory_report() {
  std::vector<std::string> fields = {"256", "mr"};
  const char* big = std::getenv("SURFACE_BENCH_512");
  if (!big || std::string(big) != "0") fields.insert(fields.begin() + 1, "512");
  std::printf("peak memory, one thread (ours_mc33_t2: two), each in a fresh process (ru_maxrss growth during the "
              "extraction; the input is loaded before):\n");
  for (const auto& f : fields)
    for (bool normals : {false, true})
      for (const char* m : {"ours_mc33", "ours_mc33_t2", "vtkFlyingEdges3D", "vtkMarchingCubes"}) {
        std::fflush(stdout);
        const pid_t pid = fork();
        if (pid == 0) {
          measure_memory(m, f, normals);
          std::fflush(stdout);
          _exit(0);
        }
        int status = 0;
        waitpid(pid, &status, 0);
      }
  return 0;
}

int main(int argc, char** argv) {
  for (int a = 1; a < argc; ++a)
    if (std::string(argv[a]) == "--memory") return memory_report();
  benchmark::Initialize(&argc, argv);
  register_all();
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
