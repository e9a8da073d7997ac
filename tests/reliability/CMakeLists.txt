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
# One daemon per port; --listen ports outside 0..65535; Workers only for the daemon's own workers.
add_test(NAME reliability.port COMMAND /usr/bin/python3 ${REL}/test_port.py $<TARGET_FILE:shearjamd> ${PYGEN})
set_tests_properties(reliability.security reliability.limits reliability.garbage reliability.port
  PROPERTIES LABELS "reliability" TIMEOUT 600)

# SQLITE_FULL on a 3 MiB tmpfs (needs root to mount; exit 77 = skipped).
add_test(NAME reliability.disk_full COMMAND /usr/bin/python3 ${REL}/test_disk_full.py $<TARGET_FILE:shearjamd> ${PYGEN})
set_tests_properties(reliability.disk_full PROPERTIES LABELS "reliability" TIMEOUT 300 SKIP_RETURN_CODE 77)

# CI variant of the crash-safety script: 3 random SIGKILLs during a 4-point sweep (N = 64).
add_test(NAME reliability.crash_kill
  COMMAND /usr/bin/python3 ${REL}/crash_kill.py $<TARGET_FILE:shearjamd> ${PYGEN} --kills 3 --n 64 --cycles 12)
set_tests_properties(reliability.crash_kill PROPERTIES LABELS "reliability" TIMEOUT 600)

# CI variant of the load test: 8 clients x 10 s, 8 stalled stream readers. The steps/s ratio with
# and without stalled readers is printed, not judged (a speed; docs/RELIABILITY.md "Load" has the
# measured one): here the job must only keep running (--min-ratio 0: more than 0 steps/s).
add_test(NAME reliability.load
  COMMAND /usr/bin/python3 ${REL}/load.py $<TARGET_FILE:shearjamd> ${PYGEN} --clients 8 --seconds 10 --stalled 8 --min-ratio 0)
set_tests_properties(reliability.load PROPERTIES LABELS "reliability" TIMEOUT 300 RUN_SERIAL TRUE)
