# libFuzzer targets for the parsers of untrusted bytes: the scene JSON parser
# and validator, and mesh import in each accepted format. A project of its own,
# built with clang and sanitizers into build/fuzz by tests/fuzz/run.sh, so the
# normal build is untouched. The input layer's sources are the renderer's own
# list (renderer/input_sources.cmake), compiled again with instrumentation.
cmake_minimum_required(VERSION 3.25)
project(snell_fuzz LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../..)

find_package(Protobuf REQUIRED)
find_package(assimp REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)

# vptr checks need RTTI that the uninstrumented libraries (protobuf, Assimp)
# do not all provide; every other undefined behaviour stops the run.
set(SANITIZE address,undefined)
add_compile_options(-O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,${SANITIZE}
                    -fno-sanitize=vptr -fno-sanitize-recover=all)
add_link_options(-fsanitize=fuzzer,${SANITIZE})

# scene.proto only: the input layer needs no queue messages.
set(GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${GEN})
add_custom_command(
  OUTPUT ${GEN}/scene.pb.cc ${GEN}/scene.pb.h
  COMMAND protobuf::protoc --proto_path=${ROOT}/proto --cpp_out=${GEN} ${ROOT}/proto/scene.proto
  DEPENDS ${ROOT}/proto/scene.proto)

include(${ROOT}/renderer/input_sources.cmake)
list(TRANSFORM SNELL_INPUT_SOURCES PREPEND ${ROOT}/renderer/)
add_library(input STATIC ${GEN}/scene.pb.cc ${SNELL_INPUT_SOURCES})
target_include_directories(input PUBLIC ${GEN} ${ROOT}/renderer/include ${ROOT}/renderer/src)
target_link_libraries(input PUBLIC protobuf::libprotobuf assimp::assimp nlohmann_json::nlohmann_json)

add_executable(fuzz_scene fuzz_scene.cpp)
target_link_libraries(fuzz_scene PRIVATE input)
foreach(format obj ply glb)
  add_executable(fuzz_mesh_${format} fuzz_mesh.cpp)
  target_compile_definitions(fuzz_mesh_${format} PRIVATE SNELL_FUZZ_FORMAT="${format}")
  target_link_libraries(fuzz_mesh_${format} PRIVATE input)
endforeach()
