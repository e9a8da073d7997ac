# shearjam_version: the build's identity for --version (and for provenance): project release, engine
# version (the dedup key's, top-level CMakeLists.txt) and the git revision the binaries were built from.
# The revision is found at build time, not at configure time, so that a rebuild after a commit reports
# the new one; the generated file is rewritten only when the revision changes (no needless relinks).
# Outside a git checkout (a source tarball) it reads "unknown", or -DSHEARJAM_GIT_REVISION=... names it.
set(SHEARJAM_GIT_REVISION "" CACHE STRING "git revision to report when the source tree is not a git checkout")
set(revision_cc ${CMAKE_CURRENT_BINARY_DIR}/git_revision.cc)
add_custom_target(shearjam_git_revision
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUT=${revision_cc}
          -DOVERRIDE=${SHEARJAM_GIT_REVISION} -P ${CMAKE_CURRENT_SOURCE_DIR}/git_revision.cmake
  BYPRODUCTS ${revision_cc}
  COMMENT "git revision for --version"
  VERBATIM)

add_library(shearjam_version STATIC version.cc ${revision_cc})
add_dependencies(shearjam_version shearjam_git_revision)
target_include_directories(shearjam_version PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(shearjam_version PRIVATE
  SHEARJAM_ENGINE_VERSION="${SHEARJAM_ENGINE_VERSION}"
  SHEARJAM_VERSION="${PROJECT_VERSION}")
