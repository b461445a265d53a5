# democap: the procedural demo capture generator. So far the procedural collider meshes (shapes.h).
add_library(fingersynth_democap STATIC shapes.cc)
add_library(fingersynth::democap ALIAS fingersynth_democap)
target_link_libraries(fingersynth_democap
  PUBLIC fingersynth::core
  PRIVATE fingersynth_warnings)
