# One static library per module. Public headers never include ITK or VTK.
anatomesh_module(core DEPS anatomesh_eigen PRIVATE_DEPS TBB::tbb OpenSSL::Crypto)
target_compile_definitions(anatomesh_core PRIVATE ANATOMESH_VERSION="${PROJECT_VERSION}")
anatomesh_module(image DEPS anatomesh_core)
anatomesh_module(mesh DEPS anatomesh_core)
# Exact predicates (intersect.cpp): the floating-point filters' error bounds assume every product
# is rounded on its own, so no contraction into fused multiply-adds there.
set_source_files_properties(mesh/intersect.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

# io: the only module that includes ITK (images) and, with report, VTK (meshes).
anatomesh_module(io DEPS anatomesh_image anatomesh_mesh nlohmann_json::nlohmann_json
                 PRIVATE_DEPS ${ITK_LIBRARIES} ${VTK_LIBRARIES} OpenSSL::Crypto ZLIB::ZLIB)
target_include_directories(anatomesh_io SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
vtk_module_autoinit(TARGETS anatomesh_io MODULES ${VTK_LIBRARIES})

# Modules below are declared once their folder holds a .cpp (anatomesh_module skips empty ones).
anatomesh_module(segment DEPS anatomesh_image)
anatomesh_module(register DEPS anatomesh_mesh)
anatomesh_module(tetra DEPS anatomesh_mesh)
set(deform_deps anatomesh_image anatomesh_mesh)
foreach(m segment register)
  if(TARGET anatomesh_${m})
    list(APPEND deform_deps anatomesh_${m})
  endif()
endforeach()
anatomesh_module(deform DEPS ${deform_deps})
anatomesh_module(report DEPS anatomesh_io anatomesh_image anatomesh_mesh PRIVATE_DEPS ${VTK_LIBRARIES})
if(TARGET anatomesh_report)
  vtk_module_autoinit(TARGETS anatomesh_report MODULES ${VTK_LIBRARIES})
endif()
