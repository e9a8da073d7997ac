# dem_core: pure physics (Eigen only). No gRPC, SQLite, spdlog or file I/O.
add_library(dem_core
  src/config.cc
  src/particles.cc
  src/world.cc
  src/measure.cc
)
target_include_directories(dem_core PUBLIC include)
find_package(Threads REQUIRED)
target_link_libraries(dem_core PUBLIC Eigen3::Eigen PRIVATE Threads::Threads)
target_compile_options(dem_core PRIVATE -O3)
if(SHEARJAM_NATIVE)
  target_compile_options(dem_core PRIVATE -march=native)
endif()

# dem_protocols: compression, oscillation, moduli, classification on top of dem_core.
add_library(dem_protocols src/protocols.cc src/placement.cc src/classify.cc src/ensemble.cc src/bisection.cc)
target_link_libraries(dem_protocols PUBLIC dem_core)

# dem_internals: the private headers of core/src, for the tests and benchmarks that check an
# internal function on its own (as Box2D's test/CMakeLists.txt grants its tests). Nothing else links it.
add_library(dem_internals INTERFACE)
target_include_directories(dem_internals INTERFACE src)
target_link_libraries(dem_internals INTERFACE dem_protocols)

# dem_codec: in-memory encodings of states (native binary, LAMMPS data/dump). Callers do the file I/O.
add_subdirectory(codec)

# shearjam-demo: a small preparation + oscillation printed per cycle (README). Examples may print.
add_executable(shearjam-demo examples/oscillate_demo.cc)
target_link_libraries(shearjam-demo PRIVATE dem_protocols)
