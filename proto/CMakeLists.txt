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

set(cpp_sources "")
set(py_sources "")
foreach(proto ${SHEARJAM_PROTO_FILES})
  file(RELATIVE_PATH rel ${SHEARJAM_PROTO_ROOT} ${proto})
  string(REGEX REPLACE "\\.proto$" "" stem ${rel})
  set(outs
    ${SHEARJAM_PROTO_OUT}/${stem}.pb.cc ${SHEARJAM_PROTO_OUT}/${stem}.pb.h
    ${SHEARJAM_PROTO_OUT}/${stem}.grpc.pb.cc ${SHEARJAM_PROTO_OUT}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${SHEARJAM_PROTO_OUT}
    COMMAND ${SHEARJAM_PROTOC}
      --proto_path=${SHEARJAM_PROTO_ROOT}
      --cpp_out=${SHEARJAM_PROTO_OUT}
      --grpc_out=${SHEARJAM_PROTO_OUT}
      --plugin=protoc-gen-grpc=${SHEARJAM_GRPC_CPP_PLUGIN}
      ${proto}
    DEPENDS ${proto}
    COMMENT "protoc (C++): ${rel}")
  list(APPEND cpp_sources ${outs})

  set(py_outs ${SHEARJAM_PYTHON_OUT}/${stem}_pb2.py ${SHEARJAM_PYTHON_OUT}/${stem}_pb2_grpc.py)
  add_custom_command(
    OUTPUT ${py_outs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${SHEARJAM_PYTHON_OUT}
    COMMAND ${SHEARJAM_PROTOC}
      --proto_path=${SHEARJAM_PROTO_ROOT}
      --python_out=${SHEARJAM_PYTHON_OUT}
      --grpc_python_out=${SHEARJAM_PYTHON_OUT}
      --plugin=protoc-gen-grpc_python=${SHEARJAM_GRPC_PYTHON_PLUGIN}
      ${proto}
    # Package markers so `import shearjam.v1.shearjam_pb2` works from <build>/python.
    COMMAND ${CMAKE_COMMAND} -E touch ${SHEARJAM_PYTHON_OUT}/shearjam/__init__.py
    COMMAND ${CMAKE_COMMAND} -E touch ${SHEARJAM_PYTHON_OUT}/shearjam/v1/__init__.py
    DEPENDS ${proto}
    COMMENT "protoc (Python): ${rel}")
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
