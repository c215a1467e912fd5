# The renderer library (libsnell) and the `snell` CLI.

# The input layer on its own, position independent so that the Python module
# links it too.
include(input_sources.cmake)
add_library(snell_input STATIC ${SNELL_INPUT_SOURCES})
target_include_directories(snell_input
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(snell_input PUBLIC snell_proto PRIVATE assimp::assimp nlohmann_json::nlohmann_json)
set_target_properties(snell_input PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(snell_renderer STATIC
  src/core/sampler.cpp
  src/core/sampling.cpp
  src/core/parallel.cpp
  src/scene/build.cpp
  src/scene/scene.cpp
  src/scene/lights.cpp
  src/scene/camera.cpp
  src/embree/device.cpp
  src/embree/bvh.cpp
  src/materials/diffuse.cpp
  src/materials/conductor.cpp
  src/materials/rough_conductor.cpp
  src/materials/dielectric.cpp
  src/materials/registry.cpp
  src/film/tile_buffer.cpp
  src/integrators/common.cpp
  src/integrators/split.cpp
  src/integrators/ray_queue.cpp
  src/integrators/path_lanes.cpp
  src/integrators/path_batch.cpp
  src/integrators/kernel_scene.cpp
  src/integrators/path_kernels.cpp
  src/integrators/path_reference.cpp
  src/integrators/path.cpp
  src/integrators/photon.cpp
  src/integrators/photon_map.cpp
  src/integrators/registry.cpp
  src/integrators/params.cpp
  src/integrators/render_image.cpp
  src/io/image_io.cpp
)
target_include_directories(snell_renderer
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(snell_renderer
  PUBLIC snell_input snell_proto TBB::tbb hwy::hwy
  PRIVATE embree OpenImageIO::OpenImageIO assimp::assimp nanoflann::nanoflann)

# The vector kernels are compiled for AVX-512, AVX2, SSE4 and Highway's
# portable fallback, and dispatched at run time. SSSE3-only CPUs take the
# fallback: a target of their own would cost build time for machines from
# before 2008.
set_source_files_properties(src/integrators/path_kernels.cpp PROPERTIES
  COMPILE_DEFINITIONS "HWY_DISABLED_TARGETS=HWY_SSSE3")

# Tests reach internals (materials, sampler, split budget) through this target.
add_library(snell_renderer_internal INTERFACE)
target_include_directories(snell_renderer_internal INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(snell_renderer_internal INTERFACE snell_renderer embree)

add_executable(snell cli/main.cpp cli/progress.cpp)
target_link_libraries(snell PRIVATE snell_renderer CLI11::CLI11)

# snell_renderer, the Python module the coordinator imports (renderer/python),
# built for the venv's interpreter into build/gen/python, which
# deploy/gen_python.sh puts on the venv's path.
option(SNELL_BUILD_PYTHON "build the snell_renderer Python module" ON)
if(SNELL_BUILD_PYTHON)
  if(NOT Python_EXECUTABLE AND EXISTS ${PROJECT_SOURCE_DIR}/.venv/bin/python)
    set(Python_EXECUTABLE ${PROJECT_SOURCE_DIR}/.venv/bin/python)
  endif()
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.10 REQUIRED CONFIG)
  pybind11_add_module(snell_renderer_python NO_EXTRAS python/module.cpp)
  target_link_libraries(snell_renderer_python PRIVATE snell_input)
  set_target_properties(snell_renderer_python PROPERTIES
    OUTPUT_NAME snell_renderer
    LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/gen/python)
endif()
