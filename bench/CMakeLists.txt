# Benchmarks (Google Benchmark). Figures and the commands that produce them: docs/performance.md.
add_executable(core_benchmark core_benchmark.cc)
target_link_libraries(core_benchmark PRIVATE fingersynth::core fingersynth::democap benchmark::benchmark
                      fingersynth_warnings)
target_compile_definitions(core_benchmark PRIVATE FINGERSYNTH_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
                          FINGERSYNTH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Synthesis speed on one core (a bench tool: one long run per configuration, median of repeats).
add_executable(fingersynth-synth-bench synth_bench.cc)
target_link_libraries(fingersynth-synth-bench PRIVATE fingersynth::synth fingersynth::ingest CLI11::CLI11
                      nlohmann_json::nlohmann_json fingersynth_warnings)

# RPC figures on loopback against a real server (started by the bench itself).
add_executable(fingersynth-rpc-bench rpc_bench.cc)
target_link_libraries(fingersynth-rpc-bench PRIVATE fingersynth::client fingersynth::synth CLI11::CLI11
                      nlohmann_json::nlohmann_json fingersynth_warnings)
target_compile_definitions(fingersynth-rpc-bench PRIVATE FINGERSYNTH_SERVER_BIN="$<TARGET_FILE:fingersynth-server>")
add_dependencies(fingersynth-rpc-bench fingersynth-server)

# kNN backends against their peers (FLANN autotuned, hnswlib) at 1e4-1e6 rows: docs/performance.md.
add_executable(fingersynth-knn-bench knn_bench.cc)
target_link_libraries(fingersynth-knn-bench PRIVATE fingersynth::index fingersynth::core flann::flann_cpp
                      HDF5::HDF5 CLI11::CLI11 nlohmann_json::nlohmann_json fingersynth_warnings)
