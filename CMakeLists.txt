# fingersynth — data-driven finger motion synthesis with interactions.
# Layers (an arrow means "may link"): service -> synth -> index -> core; ingest -> index -> core;
# clients -> proto. core/index/ingest/synth never see gRPC or protobuf.
cmake_minimum_required(VERSION 3.25)
# C is enabled because FindHDF5 needs it.
project(fingersynth VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(FINGERSYNTH_BUILD_TESTS "Build the GoogleTest suite" ON)
option(FINGERSYNTH_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(FINGERSYNTH_WERROR "Treat warnings as errors" OFF)
option(FINGERSYNTH_DCHECK "Debug invariant checks (core/check.h FS_DCHECK) in optimised builds" OFF)
if(FINGERSYNTH_DCHECK)
  add_compile_definitions(FINGERSYNTH_ENABLE_DCHECK)
endif()
set(FINGERSYNTH_SANITIZE "" CACHE STRING "Sanitizer to build with: '', address, undefined, thread")
# libFuzzer targets (fuzz/, fuzz/README.md): everything instrumented for the fuzzer's coverage and
# built with ASan + UBSan. Clang only.
option(FINGERSYNTH_FUZZ "Build the libFuzzer targets (fuzz/; Clang, ASan + UBSan)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# Warnings for our own targets only (third-party headers are SYSTEM includes). -Wshadow=local is
# GCC's (Clang, for the fuzz build, has no such option).
add_library(fingersynth_warnings INTERFACE)
target_compile_options(fingersynth_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-missing-field-initializers
                       $<$<CXX_COMPILER_ID:GNU>:-Wshadow=local>
                       $<$<BOOL:${FINGERSYNTH_WERROR}>:-Werror>)
if(FINGERSYNTH_SANITIZE)
  add_compile_options(-fsanitize=${FINGERSYNTH_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${FINGERSYNTH_SANITIZE})
endif()
if(FINGERSYNTH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang" OR NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "FINGERSYNTH_FUZZ=ON needs Clang (libFuzzer), not ${CMAKE_CXX_COMPILER_ID}: "
                        "configure a fresh build folder with CC=clang-14 CXX=clang++-14")
  endif()
  if(FINGERSYNTH_SANITIZE)
    message(FATAL_ERROR "FINGERSYNTH_FUZZ=ON brings its own sanitizers (address, undefined): "
                        "leave FINGERSYNTH_SANITIZE empty")
  endif()
  # Every target gets the fuzzer's coverage instrumentation (no libFuzzer main), but Eigen's
  # internals (fuzz/coverage_ignorelist.txt); the fuzz targets link libFuzzer itself
  # (fuzz/CMakeLists.txt). UBSan findings stop the run like ASan's.
  # The ignorelist is named relative to the build folder (Ninja compiles from there): ccache hashes
  # the flag's text, and an absolute path would miss the cache in every other checkout (CI's clone).
  file(RELATIVE_PATH _fuzz_ignorelist ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR}/fuzz/coverage_ignorelist.txt)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -fsanitize-coverage-ignorelist=${_fuzz_ignorelist})
  add_link_options(-fsanitize=address,undefined)
endif()

# Dependencies: all from Debian's packages (scripts/install_deps.sh lists them).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)   # before CGAL: its FindEigen3 defines no target
find_package(CGAL REQUIRED)
find_package(absl REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
# glTF reading and writing (core/gltf.cc only): Debian's libtinygltf-dev, a shared library.
find_package(TinyGLTF REQUIRED)
# The rest of the design card's stack: FLANN and HDF5 (the database, index/ and ingest/), protobuf and gRPC
# (proto/, service/, clients/). Found here so that a machine missing any of them fails at configure time.
find_package(flann CONFIG REQUIRED)
find_package(nanoflann CONFIG REQUIRED)  # header-only; index/knn_nanoflann.cc only
# hnswlib (header-only, no CMake package): index/knn_hnsw.cc and the kNN peers bench.
find_path(HNSWLIB_INCLUDE_DIR hnswlib/hnswlib.h REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)

# The source the build comes from (core/version.h, the Python client's version): git describe of
# the checkout at configure time (scripts/build.sh configures on every build), or the environment's
# FINGERSYNTH_SOURCE_ID where there is no checkout (the Dockerfile's build argument).
if(DEFINED ENV{FINGERSYNTH_SOURCE_ID} AND NOT "$ENV{FINGERSYNTH_SOURCE_ID}" STREQUAL "")
  set(FINGERSYNTH_SOURCE_ID "$ENV{FINGERSYNTH_SOURCE_ID}")
else()
  execute_process(COMMAND git describe --always --dirty --abbrev=12
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE FINGERSYNTH_SOURCE_ID
    OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
endif()
if(NOT FINGERSYNTH_SOURCE_ID)
  set(FINGERSYNTH_SOURCE_ID unknown)
endif()
add_subdirectory(core)
add_subdirectory(democap)
add_subdirectory(index)
add_subdirectory(ingest)
add_subdirectory(synth)
add_subdirectory(proto)
add_subdirectory(service)
add_subdirectory(clients)
add_subdirectory(tools)

if(FINGERSYNTH_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FINGERSYNTH_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(FINGERSYNTH_FUZZ)
  add_subdirectory(fuzz)
endif()
