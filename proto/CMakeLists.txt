# The one schema: C++ code is generated here at build time, Python code by deploy/gen_python.sh.
set(SNELL_PROTOS ${CMAKE_CURRENT_SOURCE_DIR}/scene.proto ${CMAKE_CURRENT_SOURCE_DIR}/queue.proto)
set(GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${GEN})

set(GEN_SRCS)
foreach(proto ${SNELL_PROTOS})
  get_filename_component(name ${proto} NAME_WE)
  set(outs ${GEN}/${name}.pb.cc ${GEN}/${name}.pb.h ${GEN}/${name}.grpc.pb.cc ${GEN}/${name}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${GEN} --grpc_out=${GEN}
      --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
      ${proto}
    DEPENDS ${proto} ${SNELL_PROTOS}
    COMMENT "protoc ${name}.proto")
  list(APPEND GEN_SRCS ${outs})
endforeach()

add_library(snell_proto STATIC ${GEN_SRCS})
target_include_directories(snell_proto PUBLIC ${GEN})
target_link_libraries(snell_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
set_target_properties(snell_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
# Generated code is not ours to lint.
target_compile_options(snell_proto PRIVATE -w)
