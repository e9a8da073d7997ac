# shearjam_proto: the generated C++ messages and gRPC stubs of proto/shearjam/v1, as their own
# library (the pattern of gRPC's examples/cpp/route_guide/CMakeLists.txt). The Python stubs are
# generated too, into <build>/python/shearjam/v1/, so the Python client can import them with
# PYTHONPATH=<build>/python.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)

set(SHEARJAM_PROTO_FILES ${CMAKE_CURRENT_SOURCE_DIR}/shearjam/v1/shearjam.proto
                         ${CMAKE_CURRENT_SOURCE_DIR}/shearjam/v1/worker.proto)
set(SHEARJAM_PROTO_ROOT ${CMAKE_CURRENT_SOURCE_DIR})
set(SHEARJAM_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(SHEARJAM_PYTHON_OUT ${CMAKE_BINARY_DIR}/python)

# Prefer the protoc that matches the found libprotobuf; the plugins come from gRPC's package.
if(TARGET protobuf::protoc)
  set(SHEARJAM_PROTOC $<TARGET_FILE:protobuf::protoc>)
else()
  set(SHEARJAM_PROTOC ${Protobuf_PROTOC_EXECUTABLE})
endif()
set(SHEARJAM_GRPC_CPP_PLUGIN $<TARGET_FILE:gRPC::grpc_cpp_plugin>)
set(SHEARJAM_GRPC_PYTHON_PLUGIN $<TARGET_FILE:gRPC::grpc_python_plugin>)

# One protoc run over `proto` into `out`: the messages (--<lang>_out) and the gRPC stubs through
# `plugin` (protoc-gen-<grpc>), producing the list `outputs`; further COMMAND lines may follow.
function(shearjam_protoc proto lang grpc plugin out outputs)
  file(RELATIVE_PATH rel ${SHEARJAM_PROTO_ROOT} ${proto})
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${out}
    COMMAND ${SHEARJAM_PROTOC}
      --proto_path=${SHEARJAM_PROTO_ROOT}
      --${lang}_out=${out}
      --${grpc}_out=${out}
      --plugin=protoc-gen-${grpc}=${plugin}
      ${proto}
    ${ARGN}
    DEPENDS ${proto}
    COMMENT "protoc (${lang}): ${rel}")
endfunction()

set(cpp_sources "")
set(py_sources "")
foreach(proto ${SHEARJAM_PROTO_FILES})
  file(RELATIVE_PATH rel ${SHEARJAM_PROTO_ROOT} ${proto})
  string(REGEX REPLACE "\\.proto$" "" stem ${rel})
  set(outs
    ${SHEARJAM_PROTO_OUT}/${stem}.pb.cc ${SHEARJAM_PROTO_OUT}/${stem}.pb.h
    ${SHEARJAM_PROTO_OUT}/${stem}.grpc.pb.cc ${SHEARJAM_PROTO_OUT}/${stem}.grpc.pb.h)
  shearjam_protoc(${proto} cpp grpc ${SHEARJAM_GRPC_CPP_PLUGIN} ${SHEARJAM_PROTO_OUT} "${outs}")
  list(APPEND cpp_sources ${outs})

  set(py_outs ${SHEARJAM_PYTHON_OUT}/${stem}_pb2.py ${SHEARJAM_PYTHON_OUT}/${stem}_pb2_grpc.py)
  shearjam_protoc(${proto} python grpc_python ${SHEARJAM_GRPC_PYTHON_PLUGIN} ${SHEARJAM_PYTHON_OUT} "${py_outs}"
    # Package markers so `import shearjam.v1.shearjam_pb2` works from <build>/python.
    COMMAND ${CMAKE_COMMAND} -E touch ${SHEARJAM_PYTHON_OUT}/shearjam/__init__.py
    COMMAND ${CMAKE_COMMAND} -E touch ${SHEARJAM_PYTHON_OUT}/shearjam/v1/__init__.py)
  list(APPEND py_sources ${py_outs})
endforeach()

add_library(shearjam_proto ${cpp_sources})
target_include_directories(shearjam_proto PUBLIC ${SHEARJAM_PROTO_OUT})
target_link_libraries(shearjam_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Generated code is not ours to warn about.
target_compile_options(shearjam_proto PRIVATE -w)

add_custom_target(shearjam_python_proto ALL DEPENDS ${py_sources})

# Where the generated Python package lives, for the client's tests.
set(SHEARJAM_PYTHON_PROTO_DIR ${SHEARJAM_PYTHON_OUT} CACHE INTERNAL "generated Python stubs (shearjam.v1)")
