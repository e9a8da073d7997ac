# Benchmarks (not timed tests): bench_shear (Google Benchmark) and export_scene, which writes the
# same scene as a LAMMPS data file for run_vs_lammps.sh. See docs/BENCHMARKS.md.
if(NOT SHEARJAM_BUILD_BENCH)
  return()
endif()
find_package(benchmark REQUIRED)

add_library(bench_scene STATIC scene.cc)
target_link_libraries(bench_scene PUBLIC dem_core)
target_compile_options(bench_scene PRIVATE -O2)

add_executable(bench_shear bench_shear.cc)
target_link_libraries(bench_shear PRIVATE bench_scene dem_core benchmark::benchmark)

if(TARGET dem_codec)
  add_executable(export_scene export_scene.cc)
  target_link_libraries(export_scene PRIVATE bench_scene dem_codec)
endif()
