# Server tests: unit tests of the store, queue and sample log (no engine runs), and integration
# tests against an in-process shearjamd with a temporary database (small, fast jobs).
add_executable(test_server_units test_store.cc test_queue.cc test_sample_log.cc test_convert.cc)
target_link_libraries(test_server_units PRIVATE shearjam_server GTest::gtest_main)
gtest_discover_tests(test_server_units DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "server")

add_executable(test_server_integration server_fixture.cc test_service.cc test_resume.cc test_tcp.cc)
target_link_libraries(test_server_integration PRIVATE shearjam_server GTest::gtest_main)
gtest_discover_tests(test_server_integration DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "server" TIMEOUT 120)
