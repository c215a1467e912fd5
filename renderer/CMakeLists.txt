# The renderer library (libsnell) and the `snell` CLI.
add_library(snell_renderer STATIC
  src/core/sampler.cpp
  src/core/sampling.cpp
  src/core/parallel.cpp
  src/schema/rules.cpp
  src/schema/json.cpp
  src/scene/parse.cpp
  src/scene/mesh_io.cpp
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
  src/integrators/path.cpp
  src/integrators/photon.cpp
  src/integrators/photon_map.cpp
  src/integrators/photon_kernel.cpp
  src/integrators/registry.cpp
  src/integrators/params.cpp
  src/integrators/render_image.cpp
  src/io/image_io.cpp
)
target_include_directories(snell_renderer
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(snell_renderer
  PUBLIC snell_proto TBB::tbb
  PRIVATE embree OpenImageIO::OpenImageIO assimp::assimp nanoflann::nanoflann)

# Tests reach internals (materials, sampler, split budget) through this target.
add_library(snell_renderer_internal INTERFACE)
target_include_directories(snell_renderer_internal INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(snell_renderer_internal INTERFACE snell_renderer embree)

add_executable(snell cli/main.cpp cli/progress.cpp)
target_link_libraries(snell PRIVATE snell_renderer CLI11::CLI11)
