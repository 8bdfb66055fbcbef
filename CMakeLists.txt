cmake_minimum_required(VERSION 3.25)
project(tinviz VERSION 0.1.0 LANGUAGES CXX)

# Options carry the project prefix so they never collide with a parent project's.
option(TINVIZ_WARNINGS_AS_ERRORS "Treat compiler warnings as errors (CI turns this on)" OFF)
option(TINVIZ_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TINVIZ_SANITIZE "Build everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TINVIZ_FUZZ "Build the libFuzzer targets in fuzz/ (clang only; implies the sanitizers)" OFF)
option(TINVIZ_PYTHON "Build the Python module tinviz (python/, pybind11) and its pytest suite" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
# The Python module is a shared object that links the static tinviz libraries into itself, so
# their code must be position-independent (Debian's default -fPIE is not enough for a .so).
# Under the sanitizers it is left out: an instrumented extension cannot be loaded into an
# uninstrumented python3 without preloading the runtime.
if(TINVIZ_PYTHON AND (TINVIZ_SANITIZE OR TINVIZ_FUZZ))
  message(STATUS "TINVIZ_PYTHON is off under TINVIZ_SANITIZE / TINVIZ_FUZZ")
  set(TINVIZ_PYTHON OFF)
endif()
if(TINVIZ_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()
# Sanitizers apply to every target, libraries included: a bug in tinviz_io found through a
# test or a fuzz target must be caught where it happens, not where the corruption shows.
# Recovery is off so that undefined behaviour fails the test (or the fuzz run) instead of
# printing a line nobody reads.
if(TINVIZ_SANITIZE OR TINVIZ_FUZZ)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(TINVIZ_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TINVIZ_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # The libraries get libFuzzer's coverage instrumentation without its main(); only the fuzz
  # executables link -fsanitize=fuzzer (fuzz/CMakeLists.txt).
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(PkgConfig REQUIRED)
# OpenImageIO through pkg-config, for the module host/oiio/ only (never the executable:
# docs/decisions.md, "Fast start"): Debian 12's CMake config names /usr/include/opencv4, which
# only exists when OpenCV's headers are installed.
pkg_check_modules(OpenImageIO REQUIRED IMPORTED_TARGET OpenImageIO)
# Debian builds cpp-httplib as a shared library; its pkg-config file carries the defines
# (TLS, zlib, brotli support) that the header must be compiled with to match it.
pkg_check_modules(httplib REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(TIFF REQUIRED)
# OME-Zarr chunks (host/io/readers/zarr_store.cpp): zlib/gzip, zstd and blosc (Debian's
# libblosc-dev 1.21, which carries lz4, zstd and zlib inside for its inner codecs).
find_package(ZLIB REQUIRED)
pkg_check_modules(blosc REQUIRED IMPORTED_TARGET blosc)
pkg_check_modules(zstd REQUIRED IMPORTED_TARGET libzstd)
# libpng and FreeType directly, so that PNG output and the mosaic's labels need no OpenImageIO.
find_package(PNG REQUIRED)
find_package(Freetype REQUIRED)
find_package(pugixml CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenCL REQUIRED)
find_package(OpenCLHeaders REQUIRED)
find_package(OpenCLHeadersCpp REQUIRED)

# The OpenCL C++ bindings, configured once for every target: exceptions on, OpenCL 1.2 as
# both target and minimum, so any 1.2+ device works. (Debian 12's opencl.hpp also fails to
# compile with target 3.0 and minimum 1.2: getContextPlatformVersion is missing.)
add_library(tinviz_opencl INTERFACE)
target_compile_definitions(tinviz_opencl INTERFACE CL_HPP_ENABLE_EXCEPTIONS
  CL_HPP_TARGET_OPENCL_VERSION=120 CL_HPP_MINIMUM_OPENCL_VERSION=120 CL_TARGET_OPENCL_VERSION=120)
target_link_libraries(tinviz_opencl INTERFACE OpenCL::OpenCL OpenCL::HeadersCpp)
add_library(tinviz::opencl ALIAS tinviz_opencl)

# One target carries the warning flags for every tinviz target.
add_library(tinviz_warnings INTERFACE)
target_compile_options(tinviz_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
  -Wno-sign-conversion $<$<BOOL:${TINVIZ_WARNINGS_AS_ERRORS}>:-Werror>)
add_library(tinviz::warnings ALIAS tinviz_warnings)

# Precise floating point everywhere: the reference is the oracle that kernels are compared
# against, and fast math would change its results from one compiler version to the next.
add_library(tinviz_fp INTERFACE)
target_compile_options(tinviz_fp INTERFACE -fno-fast-math -ffp-contract=off)
add_library(tinviz::fp ALIAS tinviz_fp)

# kernels/ holds the OpenCL C sources and the header they share with host and reference.
add_library(tinviz_shared INTERFACE)
target_include_directories(tinviz_shared INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/kernels)
add_library(tinviz::shared ALIAS tinviz_shared)

add_subdirectory(host)
add_subdirectory(reference)
add_subdirectory(bench)
add_subdirectory(host/cli)
if(TINVIZ_PYTHON)
  add_subdirectory(python)
endif()

if(TINVIZ_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TINVIZ_FUZZ)
  add_subdirectory(fuzz)
endif()
