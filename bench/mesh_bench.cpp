// Mesh measures, mesh I/O and label surfaces against VTK in the same run.
// - Measures and I/O on an icosphere of 327 680 triangles (subdivision 7), radius 50 mm: topology
//   (edges, boundary and non-manifold edges) against vtkFeatureEdges, area + volume against
//   vtkMassProperties, reading .vtp / .stl against the bare VTK readers (ours adds validation and
//   the TriMesh copy).
// - Label surfaces on the 256³ label map of the brain3 phantom (labels 1 CSF, 2 grey, 3 white;
//   nested blobs, spacing 0.75 mm): one label (2, the grey shell) by our cuberille, dual (surface
//   nets, 10 relaxation steps) and MC33 on the label's 0/1 field, both by label_marching_cubes
//   (slabs of the indicator in a reused buffer, "mc33") and by marching_cubes on a whole float copy
//   ("mc33_float": the mask -> float conversion the CLI does is included), against vtkDiscreteFlyingEdges3D and vtkDiscreteMarchingCubes; all
//   labels by our shared-interface complex + closed per-label surfaces (multilabel_surfaces)
//   against the same VTK filters with the values 1, 2, 3 (VTK emits each label's surface
//   separately; no shared interfaces). 1 and 2 threads (vtkDiscreteMarchingCubes is serial).
//   No normals; VTK's label scalars on only for the multi-label runs (ours tags faces always).
// The summary prints ratios of the median real times and, for one thread, of the median CPU
// times (on a shared machine the one-thread CPU ratio is the steadier figure).
// Repetitions are interleaved at random across benchmarks (random interleaving is switched on
// unless the command line says otherwise) so that a shared machine slows ours and the peer alike;
// the ratios of the medians are printed at the end.
//
//   build/release/bench/mesh_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
//   build/release/bench/mesh_bench --benchmark_filter=label --benchmark_repetitions=5
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/dual.hpp"
#include "anatomesh/mesh/label_marching.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/multilabel.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include <benchmark/benchmark.h>
#include <vtkCellArray.h>
#include <vtkDiscreteFlyingEdges3D.h>
#include <vtkDiscreteMarchingCubes.h>
#include <vtkImageData.h>
#include <vtkPointData.h>
#include <vtkUnsignedCharArray.h>
#include <vtkFeatureEdges.h>
#include <vtkMassProperties.h>
#include <vtkNew.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSTLReader.h>
#include <vtkSmartPointer.h>
#include <vtkXMLPolyDataReader.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <unistd.h>
#include <vector>

// vtkSMPTools.h of VTK 9.1 does not compile as C++20; only its static Initialize(int) is used,
// declared as in that header.
class vtkSMPTools {
public:
  static void Initialize(int num_threads);
};

namespace {

using namespace anatomesh;
namespace fs = std::filesystem;

const TriMesh& sphere() {
  static const TriMesh m = make_icosphere(Vec3d(10, -20, 30), 50.0, 7);
  return m;
}

vtkSmartPointer<vtkPolyData> sphere_vtk() {
  static vtkSmartPointer<vtkPolyData> pd = [] {
    auto out = vtkSmartPointer<vtkPolyData>::New();
    vtkNew<vtkPoints> pts;
    pts->SetDataTypeToDouble();
    for (const auto& p : sphere().points) pts->InsertNextPoint(p.data());
    vtkNew<vtkCellArray> cells;
    for (const auto& f : sphere().triangles) {
      const vtkIdType ids[3] = {f[0], f[1], f[2]};
      cells->InsertNextCell(3, ids);
    }
    out->SetPoints(pts);
    out->SetPolys(cells);
    return out;
  }();
  return pd;
}

fs::path bench_dir() {
  return fs::temp_directory_path() / ("anatomesh-mesh-bench-" + std::to_string(::getpid()));
}

fs::path bench_file(const std::string& ext) {
  static const fs::path dir = [] {
    fs::create_directories(bench_dir());
    return bench_dir();
  }();
  const fs::path p = dir / ("sphere" + ext);
  if (!fs::exists(p)) write_mesh(sphere(), p);
  return p;
}

void BM_Topology_Ours(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(mesh_topology(sphere()));
  state.counters["triangles"] = static_cast<double>(sphere().triangle_count());
}
BENCHMARK(BM_Topology_Ours)->Unit(benchmark::kMillisecond);

void BM_Topology_VtkFeatureEdges(benchmark::State& state) {
  auto pd = sphere_vtk();
  for (auto _ : state) {
    vtkNew<vtkFeatureEdges> fe;
    fe->SetInputData(pd);
    fe->FeatureEdgesOff();
    fe->ManifoldEdgesOff();
    fe->BoundaryEdgesOn();
    fe->NonManifoldEdgesOn();
    fe->Update();
    benchmark::DoNotOptimize(fe->GetOutput()->GetNumberOfLines());
  }
}
BENCHMARK(BM_Topology_VtkFeatureEdges)->Unit(benchmark::kMillisecond);

void BM_AreaVolume_Ours(benchmark::State& state) {
  for (auto _ : state) {
    benchmark::DoNotOptimize(mesh_area(sphere()));
    benchmark::DoNotOptimize(mesh_volume(sphere()));
  }
}
BENCHMARK(BM_AreaVolume_Ours)->Unit(benchmark::kMillisecond);

void BM_AreaVolume_VtkMassProperties(benchmark::State& state) {
  auto pd = sphere_vtk();
  for (auto _ : state) {
    vtkNew<vtkMassProperties> mp;
    mp->SetInputData(pd);
    mp->Update();
    benchmark::DoNotOptimize(mp->GetSurfaceArea());
    benchmark::DoNotOptimize(mp->GetVolume());
  }
}
BENCHMARK(BM_AreaVolume_VtkMassProperties)->Unit(benchmark::kMillisecond);

void BM_ReadVtp_Ours(benchmark::State& state) {
  const auto p = bench_file(".vtp");
  for (auto _ : state) benchmark::DoNotOptimize(read_mesh(p).triangle_count());
}
BENCHMARK(BM_ReadVtp_Ours)->Unit(benchmark::kMillisecond);

void BM_ReadVtp_Vtk(benchmark::State& state) {
  const auto p = bench_file(".vtp");
  for (auto _ : state) {
    vtkNew<vtkXMLPolyDataReader> r;
    r->SetFileName(p.c_str());
    r->Update();
    benchmark::DoNotOptimize(r->GetOutput()->GetNumberOfPolys());
  }
}
BENCHMARK(BM_ReadVtp_Vtk)->Unit(benchmark::kMillisecond);

void BM_ReadStl_Ours(benchmark::State& state) {
  const auto p = bench_file(".stl");
  for (auto _ : state) benchmark::DoNotOptimize(read_mesh(p).triangle_count());
}
BENCHMARK(BM_ReadStl_Ours)->Unit(benchmark::kMillisecond);

void BM_ReadStl_Vtk(benchmark::State& state) {
  const auto p = bench_file(".stl");
  for (auto _ : state) {
    vtkNew<vtkSTLReader> r;
    r->SetFileName(p.c_str());
    r->Update();
    benchmark::DoNotOptimize(r->GetOutput()->GetNumberOfPolys());
  }
}
BENCHMARK(BM_ReadStl_Vtk)->Unit(benchmark::kMillisecond);

// ---- Label surfaces -------------------------------------------------------------------------

constexpr int kLabel = 2; // the grey-matter shell of brain3

/// The brain3 label map at 256³ and its VTK wrapper (sharing the buffer; VTK ignores direction,
/// which is the identity here anyway).
struct LabelInput {
  Image<std::uint8_t> labels;
  vtkSmartPointer<vtkImageData> vtk;
};

const LabelInput& label_input() {
  static const LabelInput in = [] {
    LabelInput r;
    PhantomOptions o;
    o.size = 256;
    o.spacing = Vec3d(0.75, 0.75, 0.75);
    r.labels = make_phantom(PhantomKind::brain3, o).labels;
    const auto& g = r.labels.geometry();
    r.vtk = vtkSmartPointer<vtkImageData>::New();
    r.vtk->SetDimensions(int(g.size[0]), int(g.size[1]), int(g.size[2]));
    r.vtk->SetSpacing(g.spacing[0], g.spacing[1], g.spacing[2]);
    r.vtk->SetOrigin(g.origin[0], g.origin[1], g.origin[2]);
    auto arr = vtkSmartPointer<vtkUnsignedCharArray>::New();
    arr->SetArray(r.labels.data(), r.labels.count(), 1); // no copy; the image outlives it
    r.vtk->GetPointData()->SetScalars(arr);
    return r;
  }();
  return in;
}

enum class Ours { cuberille, dual, mc, mc_float, multilabel };

void label_ours(benchmark::State& state, Ours method, int threads) {
  const LabelInput& in = label_input();
  set_threads(threads);
  std::size_t tris = 0;
  for (auto _ : state) {
    switch (method) {
    case Ours::cuberille:
      tris = cuberille(in.labels.cview(), {.label = kLabel}).triangle_count();
      break;
    case Ours::dual:
      tris = dual_surface(in.labels.cview(), {.label = kLabel}).triangle_count();
      break;
    case Ours::mc:
      tris = label_marching_cubes(in.labels.cview(), {.label = kLabel}).triangle_count();
      break;
    case Ours::mc_float: {
      Image<float> f(in.labels.geometry(), 0.0f);
      const std::uint8_t* src = in.labels.data();
      float* dst = f.data();
      parallel_for(0, f.count(), 1 << 16, [&](std::int64_t a, std::int64_t b) {
        for (std::int64_t v = a; v < b; ++v) dst[v] = src[v] == kLabel ? 1.0f : 0.0f;
      });
      tris = marching_cubes(f.cview(), 0.5f, {.compute_normals = false, .cap = true})
                 .triangle_count();
      break;
    }
    case Ours::multilabel: {
      const MultiLabelSurfaces r = multilabel_surfaces(in.labels.cview());
      tris = 0;
      for (const TriMesh& m : r.surfaces) tris += m.triangle_count();
      state.counters["complex_triangles"] = double(r.complex.triangle_count());
      break;
    }
    }
    benchmark::ClobberMemory();
  }
  state.counters["triangles"] = double(tris);
  set_threads(0);
}

template <class Filter>
void label_vtk(benchmark::State& state, bool all_labels, int threads) {
  const LabelInput& in = label_input();
  vtkSMPTools::Initialize(threads);
  std::size_t tris = 0;
  for (auto _ : state) {
    vtkNew<Filter> f;
    f->SetInputData(in.vtk);
    if (all_labels) {
      f->GenerateValues(3, 1, 3);
    } else {
      f->SetValue(0, kLabel);
    }
    f->SetComputeNormals(false);
    f->SetComputeGradients(false);
    f->SetComputeScalars(all_labels);
    f->Update();
    tris = std::size_t(f->GetOutput()->GetNumberOfCells());
  }
  state.counters["triangles"] = double(tris);
}

void register_label_benchmarks() {
  auto reg = [](const std::string& name, auto fn) {
    benchmark::RegisterBenchmark(name.c_str(), fn)->Unit(benchmark::kMillisecond)->UseRealTime();
  };
  for (int t : {1, 2}) {
    const std::string th = "/threads:" + std::to_string(t);
    reg("label/one/ours_cuberille" + th, [=](benchmark::State& s) { label_ours(s, Ours::cuberille, t); });
    reg("label/one/ours_dual" + th, [=](benchmark::State& s) { label_ours(s, Ours::dual, t); });
    reg("label/one/ours_mc33" + th, [=](benchmark::State& s) { label_ours(s, Ours::mc, t); });
    reg("label/one/ours_mc33_float" + th,
        [=](benchmark::State& s) { label_ours(s, Ours::mc_float, t); });
    reg("label/one/vtkDiscreteFlyingEdges3D" + th,
        [=](benchmark::State& s) { label_vtk<vtkDiscreteFlyingEdges3D>(s, false, t); });
    reg("label/all/ours_multilabel" + th,
        [=](benchmark::State& s) { label_ours(s, Ours::multilabel, t); });
    reg("label/all/vtkDiscreteFlyingEdges3D" + th,
        [=](benchmark::State& s) { label_vtk<vtkDiscreteFlyingEdges3D>(s, true, t); });
  }
  reg("label/one/vtkDiscreteMarchingCubes/threads:1",
      [](benchmark::State& s) { label_vtk<vtkDiscreteMarchingCubes>(s, false, 1); });
  reg("label/all/vtkDiscreteMarchingCubes/threads:1",
      [](benchmark::State& s) { label_vtk<vtkDiscreteMarchingCubes>(s, true, 1); });
}

/// Prints the console report, then peer/ours ratios of the median real times of the label runs.
class LabelRatioReporter : public benchmark::ConsoleReporter {
public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.error_occurred) continue;
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name != "median") continue;
      std::string name = r.run_name.str(); // without "/real_time"
      if (const auto p = name.find("/real_time"); p != std::string::npos) name.erase(p, 10);
      times_[name] = r.GetAdjustedRealTime(); // the median, or the single run
      cpu_[name] = r.GetAdjustedCPUTime();
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    bool header = false;
    for (const auto& [name, t] : times_) {
      // name: label/<one|all>/<who>/threads:<n>
      if (name.rfind("label/", 0) != 0 || name.find("/ours_") == std::string::npos) continue;
      const auto a = name.find('/', 6), b = name.find('/', a + 1);
      const std::string set = name.substr(0, a + 1), who = name.substr(a + 1, b - a - 1),
                        th = name.substr(b);
      if (!header) {
        std::printf("\nlabel surfaces, 256^3 brain3: peer time / our time (> 1: ours faster), "
                    "medians\n");
        header = true;
      }
      for (const char* peer : {"vtkDiscreteFlyingEdges3D", "vtkDiscreteMarchingCubes"}) {
        auto it = times_.find(set + peer + th);
        if (it == times_.end() && std::string(peer) == "vtkDiscreteMarchingCubes")
          it = times_.find(set + peer + "/threads:1"); // serial peer against our 2 threads
        if (it != times_.end()) {
          std::printf("  %-26s %-10s vs %-26s %6.2fx", (set + who).c_str(), th.c_str() + 1, peer,
                      it->second / t);
          if (th == "/threads:1")
            std::printf("  (CPU %6.2fx)", cpu_[it->first] / cpu_[name]);
          std::printf("\n");
        }
      }
      if (th == "/threads:1") {
        auto it = times_.find(set + who + "/threads:2");
        if (it != times_.end())
          std::printf("  %-26s 2-thread speed-up of ours %23.2fx\n", (set + who).c_str(),
                      t / it->second);
      }
    }
  }

private:
  std::map<std::string, double> times_, cpu_;
};

} // namespace

int main(int argc, char** argv) {
  // Interleave the repetitions of all benchmarks unless the caller chose.
  std::vector<char*> args(argv, argv + argc);
  std::string interleave = "--benchmark_enable_random_interleaving=true";
  bool chosen = false;
  for (int i = 1; i < argc; ++i)
    chosen = chosen || std::string(argv[i]).rfind("--benchmark_enable_random_interleaving", 0) == 0;
  if (!chosen) args.insert(args.begin() + 1, interleave.data());
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  if (benchmark::ReportUnrecognizedArguments(n, args.data())) return 1;
  register_label_benchmarks();
  LabelRatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  std::error_code ec;
  fs::remove_all(bench_dir(), ec); // (only the file benchmarks create it)
  return 0;
}
