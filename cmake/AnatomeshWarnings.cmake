# anatomesh_module(NAME <module> DEPS <targets...> [PRIVATE_DEPS <targets...>])
# The global property ANATOMESH_MODULE_TARGETS lists every module target declared (for the CLI,
# tests and benchmarks, which link them all).
# Declares library target anatomesh_<module> from src/<module>/*.cpp (and src/<module>/detail/*.cpp),
# with the public headers in include/anatomesh/<module>/.
function(anatomesh_warnings target)
  # Designated initialisers that leave members at their defaults are the house style for Options
  # structs (DESIGN.md §4); GCC 12's -Wmissing-field-initializers flags exactly that, so it is off.
  # GCC 12's -Wrestrict has false positives inside <string> when inlining operator+ (GCC bug
  # 105329); with -Werror they would fail CI on correct code, so that one warning is off too.
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-missing-field-initializers)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(${target} PRIVATE -Wno-restrict)
  endif()
  if(ANATOMESH_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

function(anatomesh_module name)
  cmake_parse_arguments(M "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS
       ${CMAKE_CURRENT_SOURCE_DIR}/${name}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/${name}/detail/*.cpp)
  if(NOT srcs)
    return() # a module folder without sources yet: no target
  endif()
  add_library(anatomesh_${name} STATIC ${srcs})
  set_property(GLOBAL APPEND PROPERTY ANATOMESH_MODULE_TARGETS anatomesh_${name})
  add_library(anatomesh::${name} ALIAS anatomesh_${name})
  target_include_directories(anatomesh_${name} PUBLIC ${PROJECT_SOURCE_DIR}/include
                                              PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(anatomesh_${name} PUBLIC ${M_DEPS} PRIVATE ${M_PRIVATE_DEPS})
  set_target_properties(anatomesh_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  anatomesh_warnings(anatomesh_${name})
endfunction()
