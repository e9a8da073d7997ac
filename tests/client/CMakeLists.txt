# Client tests: unit tests of the CLI's parsing and output (GoogleTest), the CLI end to end against
# a real shearjamd and its embedded default (bash driver), and the Python client (pytest, run by
# Debian's /usr/bin/python3, which sees python3-grpcio/protobuf/numpy/matplotlib).
add_executable(client_unit_tests test_values.cc test_output.cc)
target_link_libraries(client_unit_tests PRIVATE shearjam_cli_lib GTest::gtest_main)
gtest_discover_tests(client_unit_tests TEST_PREFIX "client.")

add_test(NAME client_cli_e2e
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_e2e.sh
    $<TARGET_FILE:shearjam> $<TARGET_FILE:shearjamd> ${SHEARJAM_PYTHON_PROTO_DIR})
# Timeouts are hang detectors, sized for a loaded 2-core machine (ctest -j2 with a CPU hog: client_python
# took 70 s alone and over 150 s there), never a speed criterion.
set_tests_properties(client_cli_e2e PROPERTIES TIMEOUT 600)

add_test(NAME client_python
  COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
set_tests_properties(client_python PROPERTIES TIMEOUT 600
  ENVIRONMENT "SHEARJAMD=$<TARGET_FILE:shearjamd>;SHEARJAM_PROTO_PATH=${SHEARJAM_PYTHON_PROTO_DIR};PYTHONPATH=${CMAKE_SOURCE_DIR}/client/python")

# Every shell command of README.md and docs/CLIENTS.md, run as written at N = 64 (issue 11.4).
add_test(NAME client_docs
  COMMAND /usr/bin/python3 -m pytest -q -s -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/docs)
set_tests_properties(client_docs PROPERTIES TIMEOUT 900
  ENVIRONMENT "SHEARJAM_SOURCE_DIR=${CMAKE_SOURCE_DIR};SHEARJAM_BUILD_DIR=${CMAKE_BINARY_DIR}")
