# Benchmarks (not timed tests): bench_shear (Google Benchmark) and export_scene, which writes the
# same scene as a LAMMPS data file for run_vs_lammps.sh. See docs/BENCHMARKS.md.
if(NOT SHEARJAM_BUILD_BENCH)
  return()
endif()
find_package(benchmark REQUIRED)

add_library(bench_scene STATIC scene.cc)
# The dense scene (scene.h) is made by dem::prepare and cached, encoded by dem_codec, in this build folder.
target_link_libraries(bench_scene PUBLIC dem_core dem_protocols dem_codec)
target_compile_options(bench_scene PRIVATE -O2)
target_compile_definitions(bench_scene PRIVATE SHEARJAM_BENCH_CACHE_DIR="${CMAKE_CURRENT_BINARY_DIR}"
                                               SHEARJAM_ENGINE_VERSION="${SHEARJAM_ENGINE_VERSION}")

add_executable(bench_shear bench_shear.cc)
target_link_libraries(bench_shear PRIVATE bench_scene dem_core benchmark::benchmark)

add_executable(export_scene export_scene.cc)
target_link_libraries(export_scene PRIVATE bench_scene dem_codec)

add_executable(moduli_dt moduli_dt.cc)
target_link_libraries(moduli_dt PRIVATE bench_scene)

add_executable(stress_every_k stress_every_k.cc)
target_link_libraries(stress_every_k PRIVATE dem_internals)
