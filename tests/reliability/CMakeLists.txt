# Reliability (issue 7, docs/RELIABILITY.md): real shearjamd processes attacked from outside.
# Fast variants run here (label "reliability"); the long runs are the same scripts with bigger
# arguments (crash_kill.py, load.py).
set(REL ${CMAKE_CURRENT_SOURCE_DIR})
set(PYGEN ${CMAKE_BINARY_DIR}/python)
set(PYCLIENT ${CMAKE_SOURCE_DIR}/client/python)

add_test(NAME reliability.security
  COMMAND /usr/bin/python3 ${REL}/test_security.py $<TARGET_FILE:shearjamd> $<TARGET_FILE:shearjam>
          ${PYGEN} ${PYCLIENT} ${CMAKE_SOURCE_DIR}/tests/client/make_certs.sh)
add_test(NAME reliability.limits COMMAND /usr/bin/python3 ${REL}/test_limits.py $<TARGET_FILE:shearjamd> ${PYGEN})
add_test(NAME reliability.garbage COMMAND /usr/bin/python3 ${REL}/test_garbage.py $<TARGET_FILE:shearjamd> ${PYGEN})
set_tests_properties(reliability.security reliability.limits reliability.garbage
  PROPERTIES LABELS "reliability" TIMEOUT 180)
