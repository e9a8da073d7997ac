# shearjam: the command-line client. Thin: it speaks the shearjam.v1 API; the only daemon code it
# links is shearjam_server, for the embedded default (an in-process daemon on ./shearjam.db).
find_package(CLI11 CONFIG REQUIRED)
find_package(gRPC CONFIG REQUIRED)

# Everything but main() and the embedded daemon, as a library so tests can reach the parsers.
add_library(shearjam_cli_lib STATIC
  commands.cc
  connection.cc
  exit_codes.cc
  output.cc
  values.cc
)
target_include_directories(shearjam_cli_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(shearjam_cli_lib PUBLIC shearjam_proto CLI11::CLI11 gRPC::grpc++)

add_executable(shearjam main.cc embedded.cc)
target_link_libraries(shearjam PRIVATE shearjam_cli_lib shearjam_server)
