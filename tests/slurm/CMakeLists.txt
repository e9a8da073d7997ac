# Local one-node Slurm cluster smoke test (deploy/slurm/start-local-cluster.sh).
# Skips (exit 77) when slurm-wlm/munge are not installed or the test is not run as root.
# Select with `ctest -L slurm`, exclude with `ctest -LE slurm`.
find_program(SHEARJAM_BASH bash REQUIRED)

add_test(NAME slurm.local_cluster
         COMMAND ${SHEARJAM_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_local_cluster.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm.local_cluster PROPERTIES
  LABELS slurm
  SKIP_RETURN_CODE 77
  # ~21-26 s when it passes; the script's own waits are bounded well below this.
  TIMEOUT 240
  # The cluster declares this machine's cores: keep other tests from running beside it.
  RUN_SERIAL TRUE)

# shearjamd --executor slurm end to end: a sweep through sbatch-started workers equals the local
# executor's bit for bit; a worker killed mid-job (scancel) releases its job, which resumes.
add_test(NAME slurm.executor
         COMMAND ${SHEARJAM_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_slurm_executor.sh ${PROJECT_SOURCE_DIR}
                 $<TARGET_FILE:shearjamd> $<TARGET_FILE:shearjam-worker> $<TARGET_FILE:shearjam>)
set_tests_properties(slurm.executor PROPERTIES
  LABELS slurm
  SKIP_RETURN_CODE 77
  TIMEOUT 300
  RUN_SERIAL TRUE)
