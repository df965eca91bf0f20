find_package(GTest REQUIRED)
include(GoogleTest)

# tests/support: shared helpers for tests (comparators, ITK/VTK bridges for in-test references).
file(GLOB support_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
add_library(anatomesh_test_support STATIC ${support_srcs})
target_include_directories(anatomesh_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
                           ${PROJECT_SOURCE_DIR}/src)
target_include_directories(anatomesh_test_support SYSTEM PUBLIC ${ANATOMESH_ITK_INCLUDE_DIRS})
get_property(all_libs GLOBAL PROPERTY ANATOMESH_MODULE_TARGETS)
target_link_libraries(anatomesh_test_support PUBLIC ${all_libs} GTest::gtest
                      ${ANATOMESH_ITK_LIBRARIES} ${ANATOMESH_VTK_LIBRARIES} TBB::tbb)
target_compile_definitions(anatomesh_test_support PUBLIC
  ANATOMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  ANATOMESH_CLI="$<TARGET_FILE:anatomesh>")
vtk_module_autoinit(TARGETS anatomesh_test_support MODULES ${ANATOMESH_VTK_LIBRARIES})

# One test executable per folder tests/<module>/ holding *_test.cpp files.
file(GLOB test_dirs LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${test_dirs})
  get_filename_component(name ${dir} NAME)
  if(NOT IS_DIRECTORY ${dir} OR name STREQUAL "support")
    continue()
  endif()
  file(GLOB tsrcs CONFIGURE_DEPENDS ${dir}/*_test.cpp)
  if(NOT tsrcs)
    continue()
  endif()
  add_executable(anatomesh_tests_${name} ${tsrcs})
  target_link_libraries(anatomesh_tests_${name} PRIVATE anatomesh_test_support GTest::gtest_main)
  anatomesh_warnings(anatomesh_tests_${name})
  # ITK's filter templates (e.g. NeighborhoodOperator<T, 2>) trip GCC 12's -Warray-bounds at -O3
  # inside ITK's own headers; the tests instantiate them as references, so that warning is off here.
  target_compile_options(anatomesh_tests_${name} PRIVATE -Wno-array-bounds)
  if(name STREQUAL "cli")
    add_dependencies(anatomesh_tests_cli anatomesh) # the CLI tests run the built executable
  endif()
  gtest_discover_tests(anatomesh_tests_${name} DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS ${name} TIMEOUT 600)
endforeach()

# Mesh checks: CGAL (Debian libcgal-dev, header-only) as an in-test reference when installed;
# tests/mesh/mesh_check_cgal_test.cpp skips without it.
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)
find_package(CGAL QUIET)
if(CGAL_FOUND AND TARGET anatomesh_tests_mesh)
  target_link_libraries(anatomesh_tests_mesh PRIVATE CGAL::CGAL)
  target_compile_definitions(anatomesh_tests_mesh PRIVATE ANATOMESH_HAVE_CGAL=1)
endif()

# Reader robustness (tests/fuzz/): the CLI sweep over a malformed-input corpus, the fuzz targets'
# replay drivers, and with ANATOMESH_FUZZ=ON the libFuzzer targets.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/CMakeLists.txt)
  add_subdirectory(fuzz)
endif()
