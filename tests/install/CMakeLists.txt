# Installing (issue 16): `cmake --install` into a DESTDIR, `cpack -G DEB` read back with dpkg-deb,
# the maintainer scripts against recording stand-ins, the pip-installed client in a venv, --version.
# Needs cpack/dpkg-deb (cmake, dpkg) and python3-venv/python3-pip (.ci/deps.sh --test).
add_test(NAME install
  COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR})
# A hang detector for a loaded 2-core machine (cpack strips and compresses ~6 MB), not a speed criterion.
set_tests_properties(install PROPERTIES TIMEOUT 900 LABELS install
  ENVIRONMENT "SHEARJAM_SOURCE_DIR=${CMAKE_SOURCE_DIR};SHEARJAM_BUILD_DIR=${CMAKE_BINARY_DIR};SHEARJAM_VERSION=${PROJECT_VERSION};SHEARJAM_ENGINE_VERSION=${SHEARJAM_ENGINE_VERSION}")
