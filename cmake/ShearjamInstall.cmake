# Install rules and the Debian package (issue 16, "Installing").
#
#   cmake --install build --prefix /usr/local     # programs, systemd unit + env file, Python package, docs
#   cd build && cpack -G DEB                      # shearjam_<version>_<arch>.deb (prefix /usr)
#
# What goes where (prefix P, /usr/local above, /usr in the .deb):
#   P/bin/{shearjamd,shearjam,shearjam-worker}
#   P/lib/systemd/system/shearjamd.service        its ExecStart and EnvironmentFile rewritten for P at install time
#   SHEARJAM_INSTALL_SYSCONFDIR/shearjamd.env     /etc/shearjam by default, whatever P (the unit reads it there)
#   P/SHEARJAM_INSTALL_PYTHONDIR/shearjam/        the client with its generated stubs in shearjam/v1/
#   P/share/shearjam/slurm/shearjam-worker.sbatch the worker batch template (shearjamd --slurm-batch-script)
#   P/share/doc/shearjam/                         README.md, docs/, the Python example
include(GNUInstallDirs)

# Debian's python3 reads /usr/lib/python3/dist-packages and /usr/local/lib/python3/dist-packages.
set(SHEARJAM_INSTALL_PYTHONDIR "lib/python3/dist-packages" CACHE STRING
    "where the Python package goes, relative to the install prefix")
set(SHEARJAM_INSTALL_SYSCONFDIR "/etc/shearjam" CACHE PATH
    "where the daemon's environment file goes (absolute: the systemd unit names it)")

foreach(program shearjamd shearjam shearjam-worker)
  if(TARGET ${program})
    install(TARGETS ${program} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT shearjam)
  endif()
endforeach()

# The unit in deploy/ is written for /usr/local; at install time (when `--prefix` and cpack's /usr
# are known) its paths are rewritten for the real prefix, so `cmake --install --prefix X` and the
# .deb both start the shearjamd they installed.
set(unit_src ${CMAKE_SOURCE_DIR}/deploy/systemd/shearjamd.service)
install(CODE "
  set(unit_dir \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/lib/systemd/system\")
  file(READ \"${unit_src}\" unit)
  string(REPLACE \"ExecStart=/usr/local/bin/shearjamd\" \"ExecStart=\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}/shearjamd\" unit \"\${unit}\")
  string(REPLACE \"EnvironmentFile=/etc/shearjam/shearjamd.env\" \"EnvironmentFile=${SHEARJAM_INSTALL_SYSCONFDIR}/shearjamd.env\" unit \"\${unit}\")
  file(MAKE_DIRECTORY \"\${unit_dir}\")
  message(STATUS \"Installing: \${unit_dir}/shearjamd.service\")
  file(WRITE \"\${unit_dir}/shearjamd.service\" \"\${unit}\")
  list(APPEND CMAKE_INSTALL_MANIFEST_FILES \"\${CMAKE_INSTALL_PREFIX}/lib/systemd/system/shearjamd.service\")
" COMPONENT shearjam)
install(FILES deploy/systemd/shearjamd.env DESTINATION ${SHEARJAM_INSTALL_SYSCONFDIR}
        PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ COMPONENT shearjam)

install(DIRECTORY client/python/shearjam/ DESTINATION ${SHEARJAM_INSTALL_PYTHONDIR}/shearjam
        COMPONENT shearjam FILES_MATCHING PATTERN "*.py" PATTERN "__pycache__" EXCLUDE)
# The generated stubs (proto/CMakeLists.txt), where shearjam/__init__.py looks first: shearjam/v1/.
install(DIRECTORY ${SHEARJAM_PYTHON_PROTO_DIR}/shearjam/v1/ DESTINATION ${SHEARJAM_INSTALL_PYTHONDIR}/shearjam/v1
        COMPONENT shearjam FILES_MATCHING PATTERN "*.py" PATTERN "__pycache__" EXCLUDE)

install(FILES deploy/slurm/shearjam-worker.sbatch DESTINATION ${CMAKE_INSTALL_DATADIR}/shearjam/slurm
        PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE
        COMPONENT shearjam)
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT shearjam)
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs COMPONENT shearjam)
install(PROGRAMS client/python/examples/quick_sweep.py DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples
        COMPONENT shearjam)

# ---- the Debian package -----------------------------------------------------------------------
# Depends: the shared libraries' packages found by dpkg-shlibdeps (libgrpc++, libprotobuf,
# libsqlite3, libspdlog, libfmt, libstdc++ ...), then what the Python client and the maintainer
# scripts need. The maintainer scripts (deploy/debian/) make the `shearjam` system user.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME shearjam)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "shearjam maintainers <maintainers@shearjam.invalid>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "2D frictional disks under oscillatory shear as a service (gRPC daemon, CLI, Python client)")
# The extended description; cpack puts the summary above it.
set(CPACK_PACKAGE_DESCRIPTION "A discrete-element engine (Lees-Edwards, SLLOD, the linear spring-dashpot
with Coulomb friction of Otsuki & Hayakawa, PRE 101, 032905, 2020), the paper's
protocols, the daemon shearjamd that queues runs and keeps them in SQLite (a
systemd unit, installed disabled), the shearjam CLI, the Slurm worker
shearjam-worker and the Python package shearjam.")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
# DESTDIR staging with prefix /usr, so that the absolute /etc/shearjam lands in the package and the
# unit's ExecStart reads /usr/bin/shearjamd.
set(CPACK_SET_DESTDIR ON)
set(CPACK_INSTALL_PREFIX /usr)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser, python3, python3-grpcio, python3-protobuf, python3-numpy")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "python3-matplotlib")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "slurm-client")
file(WRITE ${CMAKE_BINARY_DIR}/debian/conffiles "${SHEARJAM_INSTALL_SYSCONFDIR}/shearjamd.env\n")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${CMAKE_SOURCE_DIR}/deploy/debian/postinst ${CMAKE_SOURCE_DIR}/deploy/debian/prerm
    ${CMAKE_SOURCE_DIR}/deploy/debian/postrm ${CMAKE_BINARY_DIR}/debian/conffiles)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
set(CPACK_STRIP_FILES ON)
include(CPack)
