# Robustness tests of the readers (docs/testing.md):
#  - fuzz_sweep (ctest, label fuzz): sweep.py runs the CLI's reading commands over a malformed-input
#    corpus that make_corpus.py writes into the build folder at test time;
#  - fuzz_replay_<target> (ctest, label fuzz): each libFuzzer target's LLVMFuzzerTestOneInput,
#    compiled with the normal compiler and a replay main(), over regress/<target>/;
#  - with ANATOMESH_FUZZ=ON (clang-15 only, preset `fuzz`): the libFuzzer executables
#    <target>_fuzz, built against the parsers compiled with -fsanitize=fuzzer-no-link,address,
#    undefined, without ITK or VTK.

option(ANATOMESH_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only)" OFF)

# target name → memory-only entry point it drives (see targets/<name>_fuzz.cpp).
set(ANATOMESH_FUZZ_TARGETS nifti mgh inr metaimage nrrd png ply obj off vtk_legacy vtp freesurfer gifti)

# The parsers the targets call: memory-only sources of src/io that include neither ITK nor VTK,
# and the image and mesh containers they fill (the libFuzzer build compiles only these).
set(fuzz_io_sources
  src/image/image.cpp src/image/geometry.cpp src/mesh/trimesh.cpp
  src/io/detail/nifti.cpp src/io/detail/mgh.cpp src/io/detail/inr.cpp
  src/io/detail/meta_nrrd_check.cpp src/io/detail/png_check.cpp src/io/detail/gzip_reader.cpp
  src/io/detail/io_text.cpp
  src/io/mesh_io_ply.cpp src/io/mesh_io_text.cpp src/io/mesh_io_vtk_legacy.cpp
  src/io/mesh_io_freesurfer.cpp src/io/mesh_io_gifti.cpp)
set(fuzz_io_paths "")
foreach(s ${fuzz_io_sources})
  if(EXISTS ${PROJECT_SOURCE_DIR}/${s})
    list(APPEND fuzz_io_paths ${PROJECT_SOURCE_DIR}/${s})
  endif()
endforeach()

if(ANATOMESH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "ANATOMESH_FUZZ needs clang (libFuzzer); configure with the `fuzz` preset "
                        "(CXX=clang++-15), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  set(fuzz_flags -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                 -fno-omit-frame-pointer -g)
  add_library(anatomesh_fuzz_io OBJECT ${fuzz_io_paths} targets/fuzz_support.cpp
                                       targets/fuzz_common.cpp)
  target_include_directories(anatomesh_fuzz_io PUBLIC ${PROJECT_SOURCE_DIR}/src/io
                                                      ${CMAKE_CURRENT_SOURCE_DIR}/targets)
  target_include_directories(anatomesh_fuzz_io PUBLIC ${PROJECT_SOURCE_DIR}/include)
  target_link_libraries(anatomesh_fuzz_io PUBLIC anatomesh_core ZLIB::ZLIB nlohmann_json::nlohmann_json)
  target_compile_options(anatomesh_fuzz_io PRIVATE ${fuzz_flags})
  anatomesh_warnings(anatomesh_fuzz_io)
  add_custom_target(fuzz_targets)
  foreach(t ${ANATOMESH_FUZZ_TARGETS})
    add_executable(${t}_fuzz targets/${t}_fuzz.cpp)
    target_link_libraries(${t}_fuzz PRIVATE anatomesh_fuzz_io)
    target_compile_options(${t}_fuzz PRIVATE ${fuzz_flags})
    target_link_options(${t}_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
    anatomesh_warnings(${t}_fuzz)
    add_dependencies(fuzz_targets ${t}_fuzz)
    # The seeds and regression inputs run once each (`-runs=0` on a folder).
    add_test(NAME fuzz_regress_${t} COMMAND ${t}_fuzz -runs=0 ${CMAKE_CURRENT_SOURCE_DIR}/regress/${t})
    set_tests_properties(fuzz_regress_${t} PROPERTIES LABELS fuzz TIMEOUT 300)
  endforeach()
  # The build finds bugs: a copy of the OFF target with a planted out-of-bounds read must crash
  # within a minute (the test passes when the fuzzer leaves a crash artifact).
  add_executable(planted_fuzz targets/off_fuzz.cpp)
  target_link_libraries(planted_fuzz PRIVATE anatomesh_fuzz_io)
  target_compile_definitions(planted_fuzz PRIVATE ANATOMESH_FUZZ_PLANTED_BUG=1)
  target_compile_options(planted_fuzz PRIVATE ${fuzz_flags})
  target_link_options(planted_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
  add_dependencies(fuzz_targets planted_fuzz)
  set(planted_dir ${CMAKE_CURRENT_BINARY_DIR}/planted)
  add_test(NAME fuzz_planted_bug_found
           COMMAND sh -c "rm -rf '${planted_dir}' && mkdir -p '${planted_dir}/corpus' && \
                   { '$<TARGET_FILE:planted_fuzz>' -max_total_time=60 -seed=1 \
                     -artifact_prefix='${planted_dir}/' '${planted_dir}/corpus' \
                     '${CMAKE_CURRENT_SOURCE_DIR}/regress/off' || true; } && \
                   ls '${planted_dir}'/crash-*")
  set_tests_properties(fuzz_planted_bug_found PROPERTIES LABELS fuzz TIMEOUT 120)
  return()
endif()

# ---- Normal build: replay drivers over regress/<target>/ (the real anatomesh_io library).
foreach(t ${ANATOMESH_FUZZ_TARGETS})
  if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regress/${t})
    continue()
  endif()
  add_executable(fuzz_replay_${t} targets/${t}_fuzz.cpp targets/replay_main.cpp)
  target_include_directories(fuzz_replay_${t} PRIVATE ${PROJECT_SOURCE_DIR}/src/io
                                                      ${CMAKE_CURRENT_SOURCE_DIR}/targets)
  target_sources(fuzz_replay_${t} PRIVATE targets/fuzz_common.cpp)
  target_link_libraries(fuzz_replay_${t} PRIVATE anatomesh_io)
  anatomesh_warnings(fuzz_replay_${t})
  add_test(NAME fuzz_replay_${t} COMMAND fuzz_replay_${t} ${CMAKE_CURRENT_SOURCE_DIR}/regress/${t})
  set_tests_properties(fuzz_replay_${t} PROPERTIES LABELS fuzz TIMEOUT 300)
endforeach()

# ---- The CLI sweep. Debian's python3 has numpy, nibabel and pydicom (scripts/setup installs them).
find_program(ANATOMESH_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(ANATOMESH_SYSTEM_PYTHON)
  execute_process(COMMAND ${ANATOMESH_SYSTEM_PYTHON} -c "import numpy, nibabel, pydicom"
                  RESULT_VARIABLE fuzz_py_rc OUTPUT_QUIET ERROR_QUIET)
endif()
if(NOT ANATOMESH_SYSTEM_PYTHON OR NOT fuzz_py_rc EQUAL 0)
  message(STATUS "fuzz: /usr/bin/python3 with numpy, nibabel and pydicom not found; no fuzz_sweep test")
  return()
endif()
set(fuzz_corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus)
add_test(NAME fuzz_corpus
         COMMAND ${ANATOMESH_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/make_corpus.py ${fuzz_corpus})
set_tests_properties(fuzz_corpus PROPERTIES LABELS fuzz TIMEOUT 120 FIXTURES_SETUP fuzz_corpus)
add_test(NAME fuzz_sweep
         COMMAND ${ANATOMESH_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/sweep.py
                 --cli $<TARGET_FILE:anatomesh> --corpus ${fuzz_corpus} --mode ctest --jobs 2
                 --report ${CMAKE_CURRENT_BINARY_DIR}/sweep-report.json)
set_tests_properties(fuzz_sweep PROPERTIES LABELS fuzz TIMEOUT 900 FIXTURES_REQUIRED fuzz_corpus)
# `cmake --build <dir> --target fuzz_sweep` builds the CLI first, then runs the whole sweep.
add_custom_target(fuzz_sweep
  COMMAND ${ANATOMESH_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/sweep.py --generate
          --cli $<TARGET_FILE:anatomesh> --corpus ${fuzz_corpus} --mode ctest --jobs 2
          --report ${CMAKE_CURRENT_BINARY_DIR}/sweep-report.json
  USES_TERMINAL VERBATIM)
add_dependencies(fuzz_sweep anatomesh)
