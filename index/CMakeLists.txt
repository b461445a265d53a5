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
# hnswlib's searches prefetch the entry after a neighbour list's last one (hnswalg.h,
# searchBaseLayer and searchBaseLayerST): a read 4 bytes past the list and a wrapped pointer sum.
# The value only feeds a prefetch hint, but ASan and UBSan (fatal in the sanitizer builds) stop
# there. hnswlib's own functions are left uninstrumented (index/hnswlib_sanitize_ignorelist.txt);
# ours in the same file keep every check. Named relative to the build folder, for ccache. Clang
# only (GCC has no ignorelist; its sanitizer builds, TSan's in CI, never saw these reports).
if((FINGERSYNTH_FUZZ OR FINGERSYNTH_SANITIZE) AND CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  file(RELATIVE_PATH _hnsw_ignorelist ${CMAKE_BINARY_DIR}
       ${CMAKE_CURRENT_SOURCE_DIR}/hnswlib_sanitize_ignorelist.txt)
  set_source_files_properties(knn_hnsw.cc PROPERTIES
                              COMPILE_OPTIONS -fsanitize-ignorelist=${_hnsw_ignorelist})
endif()
