cmake_minimum_required(VERSION 3.25)
project(snell LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Release builds are what users and benchmarks run. They target baseline
# x86-64 and never the build machine (-march=native): the binaries run on every
# worker of a cluster, and the path tracer's SIMD kernels pick the widest vector
# unit at run time (Highway's dynamic dispatch, renderer/src/integrators/path_kernels.cpp).
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
# No fused multiply-add unless written: a contracted a * b + c rounds once, so
# the same source would give different bits on a target with FMA (the AVX2 and
# AVX-512 kernels) and one without (SSE4, scalar), and an image must not depend
# on the worker that rendered it. GCC contracts by default outside ISO mode.
add_compile_options(-Wall -Wextra -Wno-unused-parameter -ffp-contract=off)

find_package(embree 3 REQUIRED CONFIG)
find_package(TBB REQUIRED CONFIG)
find_package(OpenImageIO 2.4 REQUIRED CONFIG)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(GTest REQUIRED CONFIG)
find_package(assimp REQUIRED CONFIG)
find_package(CLI11 REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)
find_package(nanoflann REQUIRED CONFIG PATHS /usr/share/nanoflann/cmake)
find_package(hwy REQUIRED CONFIG)

# OpenImageIO's exported config names /usr/include/opencv4, which Debian does not ship
# unless OpenCV is installed; CMake refuses a missing include directory, so drop it.
foreach(prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
  get_target_property(dirs OpenImageIO::OpenImageIO ${prop})
  if(dirs)
    list(FILTER dirs EXCLUDE REGEX "opencv4")
    set_target_properties(OpenImageIO::OpenImageIO PROPERTIES ${prop} "${dirs}")
  endif()
endforeach()

enable_testing()

add_subdirectory(proto)
add_subdirectory(renderer)
option(SNELL_BUILD_SERVICE "build the worker (service/worker)" ON)
if(SNELL_BUILD_SERVICE)
  add_subdirectory(service/worker)
endif()
option(SNELL_BUILD_TESTS "build the renderer's GoogleTest suites" ON)
if(SNELL_BUILD_TESTS)
  add_subdirectory(tests/renderer)
  if(SNELL_BUILD_SERVICE)
    add_subdirectory(tests/worker)
  endif()
endif()
# Benchmark-only tools (snell-bench); run by `make bench`, never timed in `make test`.
if(SNELL_BUILD_TESTS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tests/bench/CMakeLists.txt)
  add_subdirectory(tests/bench)
endif()
