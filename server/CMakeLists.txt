# shearjam_server: the daemon as a library (the tests start it in-process); shearjamd: its CLI.
find_package(SQLite3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(gRPC CONFIG REQUIRED)

add_library(shearjam_server
  auth.cc
  convert.cc
  convert_records.cc
  convert_results.cc
  convert_runtime.cc
  run_driver.cc
  records_jobs.cc
  records_results.cc
  store.cc
  queue.cc
  sample_log.cc
  executor.cc
  service.cc
  service_results.cc
  service_phase.cc
  server.cc
  in_process.cc
  worker_service.cc
  slurm_executor.cc
)
target_include_directories(shearjam_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(shearjam_server
  PUBLIC shearjam_proto dem_protocols dem_codec dem_core shearjam_version gRPC::grpc++ SQLite::SQLite3 spdlog::spdlog
  PRIVATE gRPC::grpc++_reflection)
# The engine version is part of the deduplication key (top-level CMakeLists.txt).
target_compile_definitions(shearjam_server PRIVATE
  SHEARJAM_ENGINE_VERSION="${SHEARJAM_ENGINE_VERSION}"
  SHEARJAM_VERSION="${PROJECT_VERSION}")

add_executable(shearjamd main.cc)
target_link_libraries(shearjamd PRIVATE shearjam_server CLI11::CLI11)
# shearjamd --version: shearjam_version (version/), linked in the top-level CMakeLists.txt.

# shearjam-worker: the remote worker the Slurm executor starts (issue 8).
add_executable(shearjam-worker worker/main.cc)
target_link_libraries(shearjam-worker PRIVATE shearjam_server CLI11::CLI11)
