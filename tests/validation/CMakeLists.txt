# Validation tools (not tests): experiments whose output goes into docs/STABILITY.md and docs/VALIDATION.md.
add_executable(stability_scan stability_scan.cc)
target_link_libraries(stability_scan PRIVATE dem_protocols Eigen3::Eigen)
target_compile_options(stability_scan PRIVATE -O2)

add_executable(noise_check noise_check.cc)
target_link_libraries(noise_check PRIVATE dem_protocols)
target_compile_options(noise_check PRIVATE -O2)

add_executable(relaxation_scan relaxation_scan.cc)
target_link_libraries(relaxation_scan PRIVATE dem_protocols)
target_compile_options(relaxation_scan PRIVATE -O2)
