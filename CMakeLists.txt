cmake_minimum_required(VERSION 3.25)
project(anatomesh VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ANATOMESH_WERROR "Treat warnings as errors" OFF)
option(ANATOMESH_BUILD_TESTS "Build the test suite" ON)
option(ANATOMESH_BUILD_BENCH "Build the benchmarks" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(AnatomeshWarnings)

find_package(TBB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
# ITK and VTK are found here but linked only by src/io, src/report and the tests (DESIGN.md §2).
find_package(ITK 5 REQUIRED COMPONENTS ITKCommon ITKIOImageBase ITKIONIFTI ITKNIFTI ITKIONRRD ITKIOMeta
             ITKIOPNG ITKIOTIFF ITKIOGDCM ITKImageIntensity
             ITKSmoothing ITKMathematicalMorphology # Smoothing, Morphology: filter tests (F)
             ITKRegionGrowing # RegionGrowing: ConnectedThreshold reference in segment tests (D)
             ITKBiasCorrection ITKClassifiers ITKStatistics ITKConnectedComponents # N4/k-means/CC refs (H)
             ITKDeformableMesh) # DeformableSimplexMesh3DFilter: simplex test and benchmark peer (E)
find_package(VTK 9 REQUIRED COMPONENTS CommonCore CommonDataModel IOLegacy IOXML IOGeometry IOPLY
             IOImage FiltersCore)
# One Eigen for the whole project: ITK 5.2 (Debian) bundles Eigen 3.3.9 unmangled in namespace
# Eigen, and its headers (itkImageIOBase.h → itkSymmetricEigenAnalysis.h) pull it in. A translation
# unit that includes both ITK and the system's Eigen 3.4 (every file of src/io and many tests) does
# not compile, and mixing versions across files would break the one-definition rule. So every
# target uses ITK's copy through `anatomesh_eigen`; the system's /usr/include/eigen3 is not used.
find_path(ANATOMESH_EIGEN_INCLUDE_DIR Eigen/Core PATHS ${ITK_INCLUDE_DIRS}
          PATH_SUFFIXES itkeigen NO_DEFAULT_PATH REQUIRED)
add_library(anatomesh_eigen INTERFACE)
target_include_directories(anatomesh_eigen SYSTEM INTERFACE ${ANATOMESH_EIGEN_INCLUDE_DIR})
set(ANATOMESH_ITK_LIBRARIES ${ITK_LIBRARIES})
set(ANATOMESH_ITK_INCLUDE_DIRS ${ITK_INCLUDE_DIRS})
set(ANATOMESH_VTK_LIBRARIES ${VTK_LIBRARIES})

# Library modules: dependencies point one way (core ← image ← segment; core ← mesh ← tetra; ...).
add_subdirectory(src)
add_subdirectory(apps/anatomesh)

if(ANATOMESH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(ANATOMESH_BUILD_BENCH AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
