# ingest: manifest reading, parallel per-take processing, corrected variants per collider class, the
# database build; and the fingersynth-ingest command.
add_library(fingersynth_ingest STATIC manifest.cc build.cc merge.cc)
add_library(fingersynth::ingest ALIAS fingersynth_ingest)
target_link_libraries(fingersynth_ingest
  PUBLIC fingersynth::index fingersynth::core
  PRIVATE nlohmann_json::nlohmann_json Threads::Threads fingersynth_warnings)

add_executable(fingersynth-ingest main.cc)
target_link_libraries(fingersynth-ingest PRIVATE fingersynth::ingest CLI11::CLI11
                      nlohmann_json::nlohmann_json fingersynth_warnings)
