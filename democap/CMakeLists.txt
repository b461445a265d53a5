# democap: the procedural demo capture (actor rig, collider shapes, activities, session writer).
file(GLOB FINGERSYNTH_DEMOCAP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER FINGERSYNTH_DEMOCAP_SOURCES EXCLUDE REGEX "_main\\.cc$")
add_library(fingersynth_democap STATIC ${FINGERSYNTH_DEMOCAP_SOURCES})
add_library(fingersynth::democap ALIAS fingersynth_democap)
target_link_libraries(fingersynth_democap PUBLIC fingersynth::core
                      PRIVATE nlohmann_json::nlohmann_json Threads::Threads fingersynth_warnings)

add_executable(fingersynth-democap democap_main.cc)
target_link_libraries(fingersynth-democap PRIVATE fingersynth::democap CLI11::CLI11 fingersynth_warnings)
