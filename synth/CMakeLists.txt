# synth: the synthesis engine (costs, motion graph, combination, final correction) and the evaluation
# metrics. No RPC types here.
file(GLOB FINGERSYNTH_SYNTH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(fingersynth_synth STATIC ${FINGERSYNTH_SYNTH_SOURCES})
add_library(fingersynth::synth ALIAS fingersynth_synth)
target_link_libraries(fingersynth_synth PUBLIC fingersynth::index fingersynth::core
                      nlohmann_json::nlohmann_json PRIVATE fingersynth_warnings)
