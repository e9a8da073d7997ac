cmake_minimum_required(VERSION 3.25)
project(shearjam VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(SHEARJAM_NATIVE "Compile the engine for this machine's CPU (-march=native)" OFF)
option(SHEARJAM_BUILD_TESTS "Build the tests" ON)
option(SHEARJAM_BUILD_BENCH "Build the benchmarks" ON)

# Engine version: part of the job deduplication key, so results of a changed engine are not reused.
# An explicit string, moved whenever the engine's results change (0.2.0: the tangential spring is
# time-centred, docs/MODEL.md §4; the preparation relaxes to mechanical equilibrium, §7),
# independently of the project's release version.
set(SHEARJAM_ENGINE_VERSION "0.2.0")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# Deterministic floating point: no contraction into FMA, no fast-math (as Box2D does).
add_compile_options(-Wall -Wextra -ffp-contract=off)

add_subdirectory(core)
add_subdirectory(version)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(server/http)
add_subdirectory(client)

# --version of the programs: release, engine version and git revision (version/).
foreach(program shearjamd shearjam shearjam-worker)
  target_link_libraries(${program} PRIVATE shearjam_version)
endforeach()
target_link_libraries(shearjamd PRIVATE shearjam_dashboard)  # --http (server/http/)

include(cmake/ShearjamInstall.cmake)

if(SHEARJAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
