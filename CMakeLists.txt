cmake_minimum_required(VERSION 3.25)
project(snell LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Release builds are what users and benchmarks run: full optimisation for this CPU.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -march=native -DNDEBUG")
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

find_package(embree 3 REQUIRED CONFIG)
find_package(TBB REQUIRED CONFIG)
find_package(OpenImageIO 2.4 REQUIRED CONFIG)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(GTest REQUIRED CONFIG)
find_package(assimp REQUIRED CONFIG)
find_package(CLI11 REQUIRED CONFIG)
find_package(nanoflann REQUIRED CONFIG PATHS /usr/share/nanoflann/cmake)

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
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/service/worker/CMakeLists.txt)
  add_subdirectory(service/worker)
endif()
add_subdirectory(tests/renderer)
