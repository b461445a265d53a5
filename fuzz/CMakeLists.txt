# libFuzzer targets (FINGERSYNTH_FUZZ=ON, Clang; fuzz/README.md). Each fuzz_<name>.cc defines
# LLVMFuzzerTestOneInput over one family of untrusted input; the libraries they link are built with
# the fuzzer's coverage instrumentation and ASan + UBSan by the top-level CMakeLists.txt.
function(fingersynth_add_fuzzer name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN} fingersynth_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
endfunction()

fingersynth_add_fuzzer(fuzz_bvh fingersynth::core)
fingersynth_add_fuzzer(fuzz_mesh fingersynth::core)
fingersynth_add_fuzzer(fuzz_json fingersynth::ingest fingersynth::core)
fingersynth_add_fuzzer(fuzz_db fingersynth::synth fingersynth::index fingersynth::core)
fingersynth_add_fuzzer(fuzz_request fingersynth::service fingersynth::proto_convert
                       fingersynth::synth)

# Seeds of fuzz_request: requests serialized from real takes (scripts/fuzz.sh runs it).
add_executable(fuzz_request_seeds request_seeds.cc)
target_link_libraries(fuzz_request_seeds PRIVATE fingersynth::proto_convert fingersynth::index
                      fingersynth::core fingersynth_warnings)
