# index: the database file (HDF5 wrapper, h5_file) and the nearest-neighbour index (FLANN, nanoflann,
# hnswlib). HDF5, FLANN, nanoflann and hnswlib types stay inside the .cc files.
file(GLOB FINGERSYNTH_INDEX_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(fingersynth_index STATIC ${FINGERSYNTH_INDEX_SOURCES})
add_library(fingersynth::index ALIAS fingersynth_index)
target_link_libraries(fingersynth_index
  PUBLIC fingersynth::core
  PRIVATE HDF5::HDF5 flann::flann_cpp nanoflann::nanoflann nlohmann_json::nlohmann_json
          fingersynth_warnings)
target_include_directories(fingersynth_index SYSTEM PRIVATE ${HNSWLIB_INCLUDE_DIR})
