# core: math, skeleton and motion, BVH, hand maps, meshes and geometry, takes and colliders, finger
# capsules, IK, collision correction, segmentation and smoothing. No RPC types here.
# CGAL headers are included only by geometry.cc and mesh_io_cgal.cc (they are slow to compile).
file(GLOB FINGERSYNTH_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(fingersynth_core STATIC ${FINGERSYNTH_CORE_SOURCES})
add_library(fingersynth::core ALIAS fingersynth_core)
# The version and source id of every binary (core/version.h; FINGERSYNTH_SOURCE_ID is set by the
# top-level CMakeLists.txt).
configure_file(version.cc.in ${CMAKE_CURRENT_BINARY_DIR}/version.cc @ONLY)
target_sources(fingersynth_core PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/version.cc)
target_include_directories(fingersynth_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(fingersynth_core
  PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format
  PRIVATE CGAL::CGAL nlohmann_json::nlohmann_json Threads::Threads TinyGLTF::TinyGLTF
          fingersynth_warnings)
target_compile_definitions(fingersynth_core PUBLIC EIGEN_MPL2_ONLY)
