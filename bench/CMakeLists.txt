# Each bench/*_bench.cpp is one Google Benchmark executable that times ours against the peer
# (ITK / VTK) in the same run. Run them all with `make bench` (bench/run prints the ratios).
find_package(benchmark REQUIRED)
# mesh_bench's label peers (vtkDiscreteFlyingEdges3D, vtkDiscreteMarchingCubes) are in
# FiltersGeneral, which no library target needs.
find_package(VTK 9 REQUIRED COMPONENTS FiltersGeneral)
file(GLOB bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
get_property(bench_libs GLOBAL PROPERTY ANATOMESH_MODULE_TARGETS)
foreach(src ${bench_srcs})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/src)
  target_include_directories(${name} SYSTEM PRIVATE ${ANATOMESH_ITK_INCLUDE_DIRS})
  target_link_libraries(${name} PRIVATE ${bench_libs} benchmark::benchmark
                        ${ANATOMESH_ITK_LIBRARIES} ${ANATOMESH_VTK_LIBRARIES} TBB::tbb)
  vtk_module_autoinit(TARGETS ${name} MODULES ${ANATOMESH_VTK_LIBRARIES})
  if(name STREQUAL "mesh_bench")
    target_link_libraries(${name} PRIVATE VTK::FiltersGeneral)
  endif()
endforeach()
# e2e_surface_bench runs the CLI as a child process (read + extract + write, one process).
if(TARGET e2e_surface_bench)
  add_dependencies(e2e_surface_bench anatomesh)
  target_compile_definitions(e2e_surface_bench PRIVATE ANATOMESH_CLI_PATH="$<TARGET_FILE:anatomesh>")
  target_link_libraries(e2e_surface_bench PRIVATE nlohmann_json::nlohmann_json)
endif()
