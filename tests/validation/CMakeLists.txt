# Validation tools (not tests): experiments whose output goes into docs/STABILITY.md and docs/VALIDATION.md.
add_executable(stability_scan stability_scan.cc)
target_link_libraries(stability_scan PRIVATE dem_protocols Eigen3::Eigen)
target_compile_options(stability_scan PRIVATE -O2)

add_executable(noise_check noise_check.cc)
target_link_libraries(noise_check PRIVATE dem_protocols)
target_compile_options(noise_check PRIVATE -O2)

add_executable(relaxation_scan relaxation_scan.cc)
target_link_libraries(relaxation_scan PRIVATE dem_protocols dem_codec)
target_compile_options(relaxation_scan PRIVATE -O2)

add_executable(relaxation_trace relaxation_trace.cc)
target_link_libraries(relaxation_trace PRIVATE dem_protocols dem_codec)
target_compile_options(relaxation_trace PRIVATE -O2)

# The campaign's data pipeline (reproduce_paper.py --tiny through a real daemon, export, resume,
# figures.py from the data alone) and the committed campaign data redrawn (docs/data/campaign).
add_test(NAME validation_campaign_pipeline
  COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign_pipeline.py)
# A hang detector sized for a loaded 2-core machine, not a speed criterion.
set_tests_properties(validation_campaign_pipeline PROPERTIES TIMEOUT 900 LABELS validation
  ENVIRONMENT "SHEARJAMD=$<TARGET_FILE:shearjamd>;SHEARJAM_PROTO_PATH=${SHEARJAM_PYTHON_PROTO_DIR};PYTHONPATH=${CMAKE_SOURCE_DIR}/client/python")

add_executable(spin_damping_pair spin_damping_pair.cc)
target_link_libraries(spin_damping_pair PRIVATE dem_protocols)
target_compile_options(spin_damping_pair PRIVATE -O2)
