// Mesh measures and mesh I/O against VTK in the same run: topology (edges, boundary and
// non-manifold edges) against vtkFeatureEdges, area + volume against vtkMassProperties, and
// reading .vtp / .stl against the bare VTK readers (ours adds validation and the TriMesh copy).
// Input: an icosphere of 327 680 triangles (subdivision 7), radius 50 mm, off the origin.
//
//   build/release/bench/mesh_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include <benchmark/benchmark.h>
#include <vtkCellArray.h>
#include <vtkFeatureEdges.h>
#include <vtkMassProperties.h>
#include <vtkNew.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSTLReader.h>
#include <vtkSmartPointer.h>
#include <vtkXMLPolyDataReader.h>

#include <filesystem>
#include <unistd.h>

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

fs::path bench_file(const std::string& ext) {
  static const fs::path dir = [] {
    auto d = fs::temp_directory_path() / ("anatomesh-mesh-bench-" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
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

} // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::error_code ec;
  fs::remove_all(bench_file(".vtp").parent_path(), ec);
  return 0;
}
