include(GoogleTest)

# Path of the read-only real data (../shared/data beside the checkout); tests that need it fail under
# CI=true when it is missing and skip with a message elsewhere (tests/test_data.h).
set(FINGERSYNTH_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Real test data")

# The build's absolute paths live in one file (tests/test_paths.h says why).
add_library(fingersynth_test_paths STATIC test_paths.cc)
target_include_directories(fingersynth_test_paths PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(fingersynth_test_paths PRIVATE
  FS_TEST_DATA_DIR="${FINGERSYNTH_DATA_DIR}"
  FS_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  FS_TEST_SERVER_BIN="$<TARGET_FILE:fingersynth-server>"
  FS_TEST_CLI_BIN="$<TARGET_FILE:fingersynth>"
  FS_TEST_INGEST_BIN="$<TARGET_FILE:fingersynth-ingest>"
  FS_TEST_PYTHON_DIR="${PROJECT_BINARY_DIR}/clients/python")
add_library(fingersynth_test_support INTERFACE)
target_include_directories(fingersynth_test_support INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(fingersynth_test_support INTERFACE fingersynth_test_paths GTest::gtest
                      GTest::gtest_main fingersynth_warnings)

# One executable per test file: tests/<layer>/<name>_test.cc -> <layer>_<name>_test.
function(fingersynth_add_tests layer)
  file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/*_test.cc)
  foreach(src ${test_sources})
    get_filename_component(name ${src} NAME_WE)
    set(target ${layer}_${name})
    add_executable(${target} ${src})
    target_link_libraries(${target} PRIVATE fingersynth_test_support ${ARGN})
    # Extra test properties for one target: set <target>_PROPERTIES before the call.
    gtest_discover_tests(${target} DISCOVERY_MODE PRE_TEST
                         PROPERTIES ENVIRONMENT "FINGERSYNTH_DATA_DIR=${FINGERSYNTH_DATA_DIR}"
                                    ${${target}_PROPERTIES})
  endforeach()
endfunction()

fingersynth_add_tests(core fingersynth::core nlohmann_json::nlohmann_json)

# Schemas and shipped examples agree (Debian's python3-jsonschema).
add_test(NAME schemas_validate_examples
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/schemas/validate_examples.py
                 $<TARGET_FILE:fingersynth-democap>)
fingersynth_add_tests(democap fingersynth::democap nlohmann_json::nlohmann_json)
fingersynth_add_tests(stack flann::flann_cpp HDF5::HDF5 gRPC::grpc++ protobuf::libprotobuf)
fingersynth_add_tests(index fingersynth::index HDF5::HDF5)
# The full demo database (135 takes), built once by a ctest fixture for the tests that need it.
set(FINGERSYNTH_DEMO_DIR "${PROJECT_BINARY_DIR}/test_out/democap")
set(FINGERSYNTH_DEMO_DB "${PROJECT_BINARY_DIR}/test_out/democap.h5")
add_test(NAME ingest_demo_db_build
         COMMAND sh -c "\"$<TARGET_FILE:fingersynth-democap>\" --out \"${FINGERSYNTH_DEMO_DIR}\" >/dev/null && \"$<TARGET_FILE:fingersynth-ingest>\" build --manifest \"${FINGERSYNTH_DEMO_DIR}/manifest.json\" --out \"${FINGERSYNTH_DEMO_DB}\" --jobs 2")
set_tests_properties(ingest_demo_db_build PROPERTIES FIXTURES_SETUP demo_db TIMEOUT 600)
set(ingest_demo_db_test_PROPERTIES FIXTURES_REQUIRED demo_db
    ENVIRONMENT "FINGERSYNTH_DEMO_DB=${FINGERSYNTH_DEMO_DB}")
fingersynth_add_tests(ingest fingersynth::ingest fingersynth::democap nlohmann_json::nlohmann_json)
add_dependencies(ingest_build_test fingersynth-ingest)
# Sharded build on a local Dask cluster (scripts/dask_build.py, Debian's python3-distributed).
add_test(NAME ingest_dask_sharded_build
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/ingest/dask_build_test.sh
                 $<TARGET_FILE:fingersynth-ingest> ${PROJECT_SOURCE_DIR} ${FINGERSYNTH_DATA_DIR})
set_tests_properties(ingest_dask_sharded_build PROPERTIES TIMEOUT 900)
set(synth_synthesize_test_PROPERTIES FIXTURES_REQUIRED demo_db
    ENVIRONMENT "FINGERSYNTH_DEMO_DB=${FINGERSYNTH_DEMO_DB}")
set(synth_stages_test_PROPERTIES FIXTURES_REQUIRED demo_db
    ENVIRONMENT "FINGERSYNTH_DEMO_DB=${FINGERSYNTH_DEMO_DB}")
set(synth_golden_output_test_PROPERTIES FIXTURES_REQUIRED demo_db
    ENVIRONMENT "FINGERSYNTH_DEMO_DB=${FINGERSYNTH_DEMO_DB}" TIMEOUT 900)
fingersynth_add_tests(synth fingersynth::synth fingersynth::ingest)
fingersynth_add_tests(proto fingersynth::proto_convert)

# Integration tests against the real server binary (tests/service): the demo database fixture, the
# ingest tool (ManipNet database), the Python client built in build/clients/python.
# The soak test (tests/service/soak_test.cc) runs for FINGERSYNTH_SOAK_SECONDS (default 150).
set(service_server_test_PROPERTIES FIXTURES_REQUIRED demo_db
    ENVIRONMENT "FINGERSYNTH_DEMO_DB=${FINGERSYNTH_DEMO_DB}" TIMEOUT 900)
set(service_soak_test_PROPERTIES FIXTURES_REQUIRED demo_db
    ENVIRONMENT "FINGERSYNTH_DEMO_DB=${FINGERSYNTH_DEMO_DB}" TIMEOUT 900)
fingersynth_add_tests(service fingersynth::client fingersynth::synth nlohmann_json::nlohmann_json)
foreach(target service_server_test service_soak_test)
  add_dependencies(${target} fingersynth-server fingersynth fingersynth-ingest fingersynth_python_client)
  target_link_libraries(${target} PRIVATE fingersynth::service)
endforeach()

# The command-line contract (docs/cli.md): --version, exit codes, --json, on the real binaries.
set(FINGERSYNTH_CLI_BINARIES $<TARGET_FILE:fingersynth-democap>)
if(FINGERSYNTH_BUILD_BENCHMARKS)
  list(APPEND FINGERSYNTH_CLI_BINARIES $<TARGET_FILE:fingersynth-synth-bench>
       $<TARGET_FILE:fingersynth-knn-bench> $<TARGET_FILE:fingersynth-rpc-bench>)
endif()
add_test(NAME tools_cli_contract
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/cli_contract_test.sh ${PROJECT_VERSION}
                 ${FINGERSYNTH_DEMO_DB} ${FINGERSYNTH_DEMO_DIR}
                 $<TARGET_FILE:fingersynth> $<TARGET_FILE:fingersynth-ingest>
                 $<TARGET_FILE:fingersynth-server> ${FINGERSYNTH_CLI_BINARIES})
set_tests_properties(tools_cli_contract PROPERTIES FIXTURES_REQUIRED demo_db TIMEOUT 600
  ENVIRONMENT "FINGERSYNTH_WHEEL=${PROJECT_BINARY_DIR}/dist/fingersynth_client-${PROJECT_VERSION}-py3-none-any.whl")
# The browser viewer in headless Chromium (Debian's chromium): its sample scene (tests/viewer), and
# `fingersynth view` of a demo synthesis with the glTF output and `fingersynth convert` around it.
if(TARGET fingersynth_viewer)
  set(FS_VIEWER_TEMPLATE ${PROJECT_BINARY_DIR}/clients/viewer/fingersynth-viewer.html)
  add_test(NAME viewer_sample_scene COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/viewer/viewer_test.sh)
  set_tests_properties(viewer_sample_scene PROPERTIES TIMEOUT 300
    ENVIRONMENT "FINGERSYNTH_VIEWER_HTML=${FS_VIEWER_TEMPLATE}")
  add_test(NAME tools_view_gltf
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/view_gltf_test.sh $<TARGET_FILE:fingersynth>
                   ${FINGERSYNTH_DEMO_DB} ${FINGERSYNTH_DEMO_DIR} ${FS_VIEWER_TEMPLATE} ${PROJECT_SOURCE_DIR})
  set_tests_properties(tools_view_gltf PROPERTIES FIXTURES_REQUIRED demo_db TIMEOUT 600)
endif()
# Blender 3.4 (Debian's, scripts/install_deps.sh): FBX and glTF through its importers and exporters.
find_program(FS_BLENDER blender)
if(FS_BLENDER)
  add_test(NAME blender_convert_round_trip
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/blender/convert_round_trip_test.sh ${FS_BLENDER}
                   $<TARGET_FILE:fingersynth> ${PROJECT_SOURCE_DIR} ${FINGERSYNTH_DEMO_DIR}
                   ${FINGERSYNTH_DATA_DIR})
  set_tests_properties(blender_convert_round_trip PROPERTIES FIXTURES_REQUIRED demo_db TIMEOUT 900)
  # The add-on, headless, against a local server and in local mode (tests/blender/run_addon_test.py).
  add_test(NAME blender_addon
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/blender/blender_addon_test.sh ${FS_BLENDER}
                   $<TARGET_FILE:fingersynth> $<TARGET_FILE:fingersynth-server> ${FINGERSYNTH_DEMO_DB}
                   ${FINGERSYNTH_DEMO_DIR} ${PROJECT_BINARY_DIR}/clients/python ${PROJECT_SOURCE_DIR}
                   ${PROJECT_BINARY_DIR}/clients/blender/fingersynth_blender.zip)
  set_tests_properties(blender_addon PROPERTIES FIXTURES_REQUIRED demo_db TIMEOUT 900)
else()
  foreach(t blender_convert_round_trip blender_addon)
    add_test(NAME ${t} COMMAND sh -c "echo 'blender not found: apt-get install blender (scripts/install_deps.sh)'; exit 1")
  endforeach()
endif()
# The Python client's BVH writer and reader round trip for joint lists in any order.
add_test(NAME clients_python_bvh
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/clients/python_bvh_test.py)
set_tests_properties(clients_python_bvh PROPERTIES TIMEOUT 60
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/clients/python")
# The Python client's hand detection by presets equals the C++ tools' on every demo and real clip.
add_test(NAME clients_python_hands
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/clients/python_hands_test.py
                 $<TARGET_FILE:fingersynth> ${FINGERSYNTH_DEMO_DIR} ${FINGERSYNTH_DATA_DIR})
set_tests_properties(clients_python_hands PROPERTIES FIXTURES_REQUIRED demo_db TIMEOUT 600
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/clients/python")
