# Test areas.
find_package(GTest REQUIRED)
include(GoogleTest)

foreach(area core server client bench validation slurm fuzz reliability install dashboard)
  add_subdirectory(${area})
endforeach()
