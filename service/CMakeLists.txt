# service: the gRPC server over one database (fingersynth-server) and its library (the service
# implementation, linked by the integration tests' in-process checks).
add_library(fingersynth_service STATIC service.cc allocator.cc security.cc)
add_library(fingersynth::service ALIAS fingersynth_service)
target_link_libraries(fingersynth_service PUBLIC fingersynth::proto_convert fingersynth::synth
                      gRPC::grpc++ PRIVATE fingersynth_warnings)

add_executable(fingersynth-server main.cc)
target_link_libraries(fingersynth-server PRIVATE fingersynth::service gRPC::grpc++_reflection CLI11::CLI11
                      fingersynth_warnings)
