# clients: the C++ client library (cpp/, used by the `fingersynth` remote commands and the
# integration tests) and the Python package (python/; its stubs are generated here at build time
# with protoc and grpc_python_plugin into ${CMAKE_CURRENT_BINARY_DIR}/python).
add_library(fingersynth_client STATIC cpp/client.cc)
add_library(fingersynth::client ALIAS fingersynth_client)
target_link_libraries(fingersynth_client PUBLIC fingersynth::proto_convert gRPC::grpc++ PRIVATE fingersynth_warnings)

find_program(FS_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
set(FS_PY_OUT ${CMAKE_CURRENT_BINARY_DIR}/python)
set(FS_PY_STUBS ${FS_PY_OUT}/fingersynth/v1/fingersynth_pb2.py ${FS_PY_OUT}/fingersynth/v1/fingersynth_pb2_grpc.py)
file(GLOB FS_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/fingersynth_client/*.py)
add_custom_command(
  OUTPUT ${FS_PY_STUBS} ${FS_PY_OUT}/fingersynth_client/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${FS_PY_OUT}/fingersynth_client
  COMMAND protobuf::protoc --proto_path=${PROJECT_SOURCE_DIR}/proto --python_out=${FS_PY_OUT}
          --pyi_out=${FS_PY_OUT} --grpc_python_out=${FS_PY_OUT}
          --plugin=protoc-gen-grpc_python=${FS_GRPC_PYTHON_PLUGIN}
          ${PROJECT_SOURCE_DIR}/proto/fingersynth/v1/fingersynth.proto
  COMMAND ${CMAKE_COMMAND} -E touch ${FS_PY_OUT}/fingersynth/__init__.py ${FS_PY_OUT}/fingersynth/v1/__init__.py
          ${FS_PY_OUT}/fingersynth/v1/py.typed ${FS_PY_OUT}/fingersynth_client/py.typed
  COMMAND ${CMAKE_COMMAND} -E copy ${FS_PY_SOURCES} ${FS_PY_OUT}/fingersynth_client/
  COMMAND ${CMAKE_COMMAND} -E copy ${FS_PY_OUT}/_version.py ${FS_PY_OUT}/fingersynth_client/_version.py
  DEPENDS ${PROJECT_SOURCE_DIR}/proto/fingersynth/v1/fingersynth.proto ${FS_PY_SOURCES}
  COMMENT "Python client: stubs (protoc, grpc_python_plugin) and package")
add_custom_target(fingersynth_python_client ALL DEPENDS ${FS_PY_STUBS} ${FS_PY_OUT}/fingersynth_client/__init__.py)
# The version (one place: CMake's project version and the source id of core/version.h), the
# package metadata, and a wheel of the whole (stubs, typing stubs, the client): dist/*.whl, for
# `pip install` into a virtualenv or a --target folder (Debian's system Python is externally
# managed). Built offline with Debian's setuptools and wheel (--no-build-isolation --no-index).
configure_file(python/_version.py.in ${FS_PY_OUT}/_version.py @ONLY)
configure_file(python/pyproject.toml.in ${FS_PY_OUT}/pyproject.toml @ONLY)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/README.md ${FS_PY_OUT}/README.md COPYONLY)
set(FS_PY_WHEEL ${PROJECT_BINARY_DIR}/dist/fingersynth_client-${PROJECT_VERSION}-py3-none-any.whl)
add_custom_command(
  OUTPUT ${FS_PY_WHEEL}
  COMMAND ${CMAKE_COMMAND} -E rm -rf ${FS_PY_OUT}/build ${FS_PY_OUT}/fingersynth_client.egg-info
  COMMAND /usr/bin/python3 -m pip wheel --quiet --no-deps --no-build-isolation --no-index
          ${FS_PY_OUT} -w ${PROJECT_BINARY_DIR}/dist
  DEPENDS fingersynth_python_client ${FS_PY_OUT}/pyproject.toml ${FS_PY_OUT}/_version.py
          ${FS_PY_STUBS} ${FS_PY_SOURCES}
  COMMENT "Python client: wheel")
add_custom_target(fingersynth_python_wheel ALL DEPENDS ${FS_PY_WHEEL})

# The browser viewer's page template (clients/viewer: three.js from npm, bundled and inlined by
# esbuild; `fingersynth view` fills in the scene). npm ci runs once into the build folder, from the
# pinned package-lock.json. Without Node.js/npm (or with -DFINGERSYNTH_VIEWER=OFF) the rest builds
# and `fingersynth view` says the template is missing.
option(FINGERSYNTH_VIEWER "Build the browser viewer's page (needs node and npm)" ON)
find_program(FS_NPM npm)
if(FINGERSYNTH_VIEWER AND FS_NPM)
  set(FS_VIEWER_OUT ${CMAKE_CURRENT_BINARY_DIR}/viewer)
  file(GLOB FS_VIEWER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/viewer/src/*)
  add_custom_command(
    OUTPUT ${FS_VIEWER_OUT}/fingersynth-viewer.html
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/viewer/build.sh ${FS_VIEWER_OUT}
    COMMAND ${CMAKE_COMMAND} -E touch ${FS_VIEWER_OUT}/fingersynth-viewer.html
    DEPENDS ${FS_VIEWER_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/viewer/build.sh
            ${CMAKE_CURRENT_SOURCE_DIR}/viewer/build.mjs ${CMAKE_CURRENT_SOURCE_DIR}/viewer/package.json
            ${CMAKE_CURRENT_SOURCE_DIR}/viewer/package-lock.json
    COMMENT "Viewer: page template (npm ci once, esbuild)")
  add_custom_target(fingersynth_viewer ALL DEPENDS ${FS_VIEWER_OUT}/fingersynth-viewer.html)
elseif(FINGERSYNTH_VIEWER)
  message(WARNING "npm not found: the viewer's page (fingersynth view) is not built")
endif()

# The Blender add-on (clients/blender) as an installable zip, self-contained: the add-on, the Python
# client and its generated stubs (grpc itself is Debian's python3-grpcio, which Blender's system
# Python imports).
set(FS_BLENDER_ZIP ${CMAKE_CURRENT_BINARY_DIR}/blender/fingersynth_blender.zip)
file(GLOB FS_BLENDER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/blender/fingersynth_blender/*.py)
add_custom_command(
  OUTPUT ${FS_BLENDER_ZIP}
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/blender/make_zip.py --build-python ${FS_PY_OUT}
          --out ${FS_BLENDER_ZIP}
  DEPENDS fingersynth_python_client ${FS_BLENDER_SOURCES} ${FS_PY_SOURCES} ${FS_PY_STUBS}
          ${CMAKE_CURRENT_SOURCE_DIR}/blender/make_zip.py
  COMMENT "Blender add-on: zip")
add_custom_target(fingersynth_blender_addon ALL DEPENDS ${FS_BLENDER_ZIP})
