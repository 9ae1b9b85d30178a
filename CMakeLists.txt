cmake_minimum_required(VERSION 3.21)
project(c2f VERSION 0.1.0 DESCRIPTION "Coarse-to-fine 3D object recognition and 6-DoF pose estimation" LANGUAGES CXX)

option(C2F_BUILD_TESTS "Build the Catch2 tests" ${PROJECT_IS_TOP_LEVEL})
option(C2F_BUILD_EXAMPLES "Build the examples, the c2f tool and the benchmarks" ${PROJECT_IS_TOP_LEVEL})
option(C2F_BUILD_BENCHMARKS "Build examples/bench (needs C2F_BUILD_EXAMPLES)" ON)
option(C2F_BUILD_PCL_BENCHMARKS "Build examples/bench/end_to_end, c2f against PCL's recognition pipeline (PCL's recognition and registration headers compile slowly, so the test workflow leaves it out)" OFF)
option(C2F_CONSUMER_TEST "Test an installed copy with the find_package(c2f) consumer" ON)
option(C2F_HNSWLIB_NO_SIMD "Build hnswlib without its hand-written SIMD (its prefetches read past list ends, which ASan reports)" OFF)
option(C2F_NATIVE_ARCH "Compile the project's own programs (never the library target) with -march=native" ON)
option(C2F_INSTALL "Install the headers, the CMake package and the c2f tool" ${PROJECT_IS_TOP_LEVEL})

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nanoflann REQUIRED)

# ---- the core: header-only, Eigen + nanoflann -------------------------------------------------
add_library(c2f INTERFACE)
add_library(c2f::c2f ALIAS c2f)
target_include_directories(c2f INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                         $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(c2f INTERFACE cxx_std_17)
target_link_libraries(c2f INTERFACE Eigen3::Eigen nanoflann::nanoflann Threads::Threads)
set(c2f_targets c2f)
set(c2f_components "")

# ---- optional adapters -------------------------------------------------------------------------
# c2f_add_adapter(NAME [libraries...]): the INTERFACE target c2f_NAME (c2f::NAME, component NAME of
# find_package(c2f)) with the headers of adapters/NAME/include, linking c2f and the libraries given.
function(c2f_add_adapter name)
  add_library(c2f_${name} INTERFACE)
  add_library(c2f::${name} ALIAS c2f_${name})
  set_target_properties(c2f_${name} PROPERTIES EXPORT_NAME ${name})
  target_include_directories(c2f_${name} INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/adapters/${name}/include>
                                                   $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(c2f_${name} INTERFACE c2f ${ARGN})
  if(C2F_INSTALL)
    install(DIRECTORY adapters/${name}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  endif()
  set(c2f_targets ${c2f_targets} c2f_${name} PARENT_SCOPE)
  set(c2f_components ${c2f_components} ${name} PARENT_SCOPE)
endfunction()

find_path(C2F_HNSWLIB_INCLUDE_DIR hnswlib/hnswlib.h)
if(C2F_HNSWLIB_INCLUDE_DIR)
  c2f_add_adapter(hnswlib)
  target_include_directories(c2f_hnswlib SYSTEM INTERFACE "$<BUILD_INTERFACE:${C2F_HNSWLIB_INCLUDE_DIR}>")
  if(C2F_HNSWLIB_NO_SIMD)
    target_compile_definitions(c2f_hnswlib INTERFACE NO_MANUAL_VECTORIZATION)
  endif()
endif()

find_package(OpenMP QUIET)  # faiss-config.cmake links OpenMP::OpenMP_CXX without finding it
if(OpenMP_CXX_FOUND)
  find_package(faiss CONFIG QUIET)
endif()
if(faiss_FOUND)
  c2f_add_adapter(faiss faiss)
endif()
find_package(nlohmann_json 3 QUIET)
if(nlohmann_json_FOUND)  # BOP data sets: models_info, scene_camera, scene_gt, results CSV
  c2f_add_adapter(bop nlohmann_json::nlohmann_json)
endif()
option(C2F_WITH_PCL "Build the PCL adapter (c2f::pcl) when PCL is found" ON)
if(C2F_WITH_PCL)
  enable_language(C)  # FindMPI needs it
  find_package(MPI QUIET COMPONENTS C)  # Debian's VTK (pulled in by PCL's io) links MPI::MPI_C without finding it
  if(NOT TARGET MPI::MPI_C)  # no MPI found: an empty target satisfies VTK's link interface (c2f uses no MPI)
    add_library(MPI::MPI_C INTERFACE IMPORTED)
  endif()
  find_package(PCL 1.13 QUIET COMPONENTS common io features search kdtree segmentation sample_consensus filters octree)
endif()
if(PCL_FOUND)
  c2f_add_adapter(pcl ${PCL_LIBRARIES})
  target_include_directories(c2f_pcl SYSTEM INTERFACE "$<BUILD_INTERFACE:${PCL_INCLUDE_DIRS}>")
  if(TARGET c2f_bop)  # c2f/pcl/workflow.hpp: BOP models folders, the database's feature settings (JSON)
    target_link_libraries(c2f_pcl INTERFACE c2f_bop)
  endif()
endif()
option(C2F_WITH_OPENCV "Build the OpenCV adapter (c2f::opencv: SIFT, RGB-D frames, model building) when OpenCV is found" ON)
if(C2F_WITH_OPENCV)
  find_package(OpenCV 4 QUIET COMPONENTS core imgproc imgcodecs features2d)
endif()
if(OpenCV_FOUND)
  c2f_add_adapter(opencv opencv_core opencv_imgproc opencv_imgcodecs opencv_features2d)
  target_include_directories(c2f_opencv SYSTEM INTERFACE "$<BUILD_INTERFACE:${OpenCV_INCLUDE_DIRS}>")
  if(TARGET c2f_bop)  # c2f/opencv/bop.hpp: the images of BOP data sets
    target_link_libraries(c2f_opencv INTERFACE c2f_bop)
  endif()
  # code that can use OpenCV where it is linked (c2f/pcl/workflow.hpp: SIFT, BOP images) tests this
  target_compile_definitions(c2f_opencv INTERFACE C2F_HAVE_OPENCV_ADAPTER)
endif()
message(STATUS "c2f: optional components found: ${c2f_components}")

# ---- package config: installed, and exported from the build tree -------------------------------
# find_package(c2f) works against an install prefix and against this build folder (c2f_DIR=<build>);
# add_subdirectory(c2f) users get the same c2f::NAME targets as aliases.
configure_package_config_file(cmake/c2fConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/c2fConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/c2f)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/c2fConfigVersion.cmake COMPATIBILITY SameMinorVersion
                                 ARCH_INDEPENDENT)
export(TARGETS ${c2f_targets} NAMESPACE c2f:: FILE ${CMAKE_CURRENT_BINARY_DIR}/c2fTargets.cmake)
if(C2F_INSTALL)
  set(C2F_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/cmake/c2f)
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS ${c2f_targets} EXPORT c2fTargets)
  install(EXPORT c2fTargets NAMESPACE c2f:: DESTINATION ${C2F_CMAKE_DIR})
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/c2fConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/c2fConfigVersion.cmake
          DESTINATION ${C2F_CMAKE_DIR})
endif()

if(PROJECT_IS_TOP_LEVEL)
  include(cmake/docs.cmake)
endif()

# ---- the project's own programs ----------------------------------------------------------------
if(C2F_BUILD_TESTS OR C2F_BUILD_EXAMPLES)
  # strict warnings on our own targets only, never exported
  add_library(c2f_warnings INTERFACE)
  target_compile_options(c2f_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")  # GCC 12 false positives inside Eigen AVX-512 code
    target_compile_options(c2f_warnings INTERFACE -Wno-maybe-uninitialized)
  endif()
  # -march=native only where no PCL library is linked: PCL's binaries were built for generic x86-64,
  # and Eigen objects laid out for AVX-512 alignment crash inside them.
  add_library(c2f_project_options INTERFACE)
  target_link_libraries(c2f_project_options INTERFACE c2f_warnings)
  if(C2F_NATIVE_ARCH)
    target_compile_options(c2f_project_options INTERFACE -march=native)
  endif()
endif()
if(C2F_BUILD_EXAMPLES AND TARGET c2f::pcl)
  # c2f/pcl/workflow.hpp compiled once (C2F_SEPARATE_COMPILATION) for the tool, the PCL tests and the
  # benchmarks: PCL's heavy headers are parsed by this library and by the translation units that use PCL.
  add_library(c2f_pcl_workflow STATIC adapters/pcl/src/workflow.cpp)
  target_compile_definitions(c2f_pcl_workflow PUBLIC C2F_SEPARATE_COMPILATION)
  target_link_libraries(c2f_pcl_workflow PUBLIC c2f::pcl PRIVATE c2f_warnings)
  if(TARGET c2f::opencv)  # SIFT beside SHOT in train / recognize, BOP images
    target_link_libraries(c2f_pcl_workflow PUBLIC c2f::opencv)
  endif()
endif()
# The workflow above, then tests/, then examples/: Ninja 1.11 starts the compiles that are ready in the order the
# build file lists them, which is this order, and the workflow and the test binaries' translation units are the
# longest (started last, they compiled alone at the end of a 2-core build; docs/history/ci_time.md). tests/ uses
# the example libraries (c2f_synth, ...) by name; CMake resolves the names when it generates the build.
if(C2F_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(C2F_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
# libFuzzer harnesses (clang): each also runs as a test for a fixed budget (docs/fuzzing.md says how to run
# them longer). The sanitizer preset turns them on. After examples/: they set a compile option on c2f_synth's
# evaluate.cpp.
option(C2F_BUILD_FUZZERS "Build the libFuzzer harnesses of the file readers (clang) and run each as a test" OFF)
if(C2F_BUILD_TESTS AND C2F_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
