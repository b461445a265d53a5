# synth: the synthesis engine (stages, costs, motion graph, combination, final correction) and the
# evaluation metrics. No RPC types here.
#
# fingersynth::synth_options is the options and method tables alone (no engine): the protocol's
# conversions (proto/) and the clients use it without linking the engine.
set(FINGERSYNTH_SYNTH_OPTION_SOURCES
    ${CMAKE_CURRENT_SOURCE_DIR}/method.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/option_table.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/options.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/weights.cc)
add_library(fingersynth_synth_options STATIC ${FINGERSYNTH_SYNTH_OPTION_SOURCES})
add_library(fingersynth::synth_options ALIAS fingersynth_synth_options)
target_link_libraries(fingersynth_synth_options PUBLIC fingersynth::core nlohmann_json::nlohmann_json
                      PRIVATE fingersynth_warnings)

file(GLOB FINGERSYNTH_SYNTH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(REMOVE_ITEM FINGERSYNTH_SYNTH_SOURCES ${FINGERSYNTH_SYNTH_OPTION_SOURCES})
add_library(fingersynth_synth STATIC ${FINGERSYNTH_SYNTH_SOURCES})
add_library(fingersynth::synth ALIAS fingersynth_synth)
target_link_libraries(fingersynth_synth PUBLIC fingersynth::synth_options fingersynth::index fingersynth::core
                      nlohmann_json::nlohmann_json PRIVATE fingersynth_warnings)
