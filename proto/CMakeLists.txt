# proto: the wire protocol (fingersynth/v1/fingersynth.proto), its generated C++ messages and gRPC
# stubs (fingersynth_proto), and the conversions between engine types and messages
# (fingersynth_proto_convert: convert.h for the core types, convert_rpc.h for each RPC's requests
# and responses). Only service/ and clients/ link these.
set(FS_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${FS_PROTO_OUT})
find_program(FS_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
set(FS_PROTO_GENERATED "")
# fingersynth/v1/fingersynth.proto (ours) and grpc/health/v1/health.proto (the standard health
# protocol, for the clients' health checks).
foreach(name fingersynth/v1/fingersynth grpc/health/v1/health)
  set(out ${FS_PROTO_OUT}/${name}.pb.cc ${FS_PROTO_OUT}/${name}.pb.h
          ${FS_PROTO_OUT}/${name}.grpc.pb.cc ${FS_PROTO_OUT}/${name}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${out}
    COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${FS_PROTO_OUT}
            --grpc_out=${FS_PROTO_OUT} --plugin=protoc-gen-grpc=${FS_GRPC_CPP_PLUGIN}
            ${CMAKE_CURRENT_SOURCE_DIR}/${name}.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}.proto
    COMMENT "protoc ${name}.proto (C++ messages and gRPC stubs)")
  list(APPEND FS_PROTO_GENERATED ${out})
endforeach()
add_library(fingersynth_proto STATIC ${FS_PROTO_GENERATED})
add_library(fingersynth::proto ALIAS fingersynth_proto)
# Generated code: not held to our warning flags.
target_include_directories(fingersynth_proto SYSTEM PUBLIC ${FS_PROTO_OUT})
target_link_libraries(fingersynth_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

# No engine (fingersynth::synth) here, so that clients do not link it: core, the index's headers
# (plain structs: DatabaseContents, DatabaseSearchResult; no index library) and the option tables.
add_library(fingersynth_proto_convert STATIC convert.cc convert_rpc.cc)
add_library(fingersynth::proto_convert ALIAS fingersynth_proto_convert)
target_link_libraries(fingersynth_proto_convert PUBLIC fingersynth::proto fingersynth::synth_options
                      fingersynth::core nlohmann_json::nlohmann_json PRIVATE fingersynth_warnings)
