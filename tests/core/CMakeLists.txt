# Core engine and protocol tests: one executable per unit (GoogleTest, run by ctest).
function(shearjam_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main dem_core)
  if(TARGET dem_protocols)
    target_link_libraries(${name} PRIVATE dem_protocols)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30)
endfunction()

shearjam_add_test(test_world_physics test_world_physics.cc)
shearjam_add_test(test_world_engine test_world_engine.cc)
shearjam_add_test(test_classify test_classify.cc)
shearjam_add_test(test_protocols test_protocols.cc)
