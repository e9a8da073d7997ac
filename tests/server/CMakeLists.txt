# Server tests: unit tests of the store, queue and sample log (no engine runs), and integration
# tests against an in-process shearjamd with a temporary database (small, fast jobs).
add_executable(test_server_units test_store.cc test_queue.cc test_sample_log.cc test_convert.cc test_extension.cc)
target_link_libraries(test_server_units PRIVATE shearjam_server GTest::gtest_main)
target_compile_definitions(test_server_units PRIVATE SHEARJAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(test_server_units DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "server")

add_executable(test_server_integration server_fixture.cc test_service.cc test_resume.cc test_tcp.cc
               test_quality_service.cc test_ensemble_service.cc test_provenance.cc)
target_link_libraries(test_server_integration PRIVATE shearjam_server GTest::gtest_main)
gtest_discover_tests(test_server_integration DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "server" TIMEOUT 300)

# Not a test: a measurement (docs/BENCHMARKS.md). Run: bench_persistence [N] [cycles] [omega] [samples] [repeats]
add_executable(bench_persistence bench_persistence.cc)
target_link_libraries(bench_persistence PRIVATE shearjam_server)

# A real daemon process killed with SIGKILL mid-job, restarted on the same database.
add_test(NAME server.kill9_resume
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/kill9_test.py $<TARGET_FILE:shearjamd> ${CMAKE_BINARY_DIR}/python)
set_tests_properties(server.kill9_resume PROPERTIES LABELS "server" TIMEOUT 300)
