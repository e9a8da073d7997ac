# Core engine and protocol tests: one executable per unit (GoogleTest, run by ctest).
function(shearjam_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main dem_protocols dem_core)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30)
endfunction()

shearjam_add_test(test_world_physics test_world_physics.cc)
shearjam_add_test(test_world_engine test_world_engine.cc)
shearjam_add_test(test_classify test_classify.cc)
shearjam_add_test(test_ensemble test_ensemble.cc)
shearjam_add_test(test_bisection test_bisection.cc)
shearjam_add_test(test_protocols test_protocols.cc)
target_link_libraries(test_protocols PRIVATE dem_internals dem_codec)  # fourierModuli (core/src/protocols_testing.h)
shearjam_add_test(test_mirror test_mirror.cc)

# State codec (native blobs, LAMMPS data/dump).
shearjam_add_test(test_codec test_codec.cc)
target_link_libraries(test_codec PRIVATE dem_codec)
# Quality of a modulus (noise, drift, flags); resumes through encoded checkpoints.
shearjam_add_test(test_quality test_quality.cc)
target_link_libraries(test_quality PRIVATE dem_codec dem_internals)  # cycleNoise, fourierModuli
# With Debian's lammps installed, test_codec also checks that LAMMPS reads our data files.
find_program(SHEARJAM_LMP lmp)
if(SHEARJAM_LMP)
  target_compile_definitions(test_codec PRIVATE SHEARJAM_LMP="${SHEARJAM_LMP}")
endif()
