# The `fingersynth` command line. Subcommands grow with the layers: inspect and correct (core) now;
# synthesize/eval (synth); health/info/query and synthesize --server (clients).
add_executable(fingersynth fingersynth/main.cc fingersynth/inspect_command.cc
               fingersynth/synth_command.cc fingersynth/eval_command.cc fingersynth/svg_plot.cc
               fingersynth/remote_command.cc fingersynth/convert_command.cc
               fingersynth/view_command.cc)
# `fingersynth view`'s page template (clients/viewer, the fingersynth_viewer target).
set_source_files_properties(fingersynth/view_command.cc PROPERTIES COMPILE_DEFINITIONS
  FINGERSYNTH_VIEWER_TEMPLATE="${PROJECT_BINARY_DIR}/clients/viewer/fingersynth-viewer.html")
target_link_libraries(fingersynth PRIVATE fingersynth::client fingersynth::synth fingersynth::ingest fingersynth::core CLI11::CLI11 nlohmann_json::nlohmann_json
                      fingersynth_warnings)
