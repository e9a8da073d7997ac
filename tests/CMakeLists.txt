# Test areas; each is optional so that parts can land independently.
find_package(GTest REQUIRED)
include(GoogleTest)

foreach(area core server client bench validation slurm fuzz reliability install dashboard)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()
