# shearjam_dashboard: shearjamd --http, pages and JSON/SSE over the daemon's own gRPC service (its
# in-process channel). HTTP from Debian's libcpp-httplib-dev (a compiled library, found by pkg-config).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

add_library(shearjam_dashboard STATIC dashboard.cc pages.cc)
target_include_directories(shearjam_dashboard PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(shearjam_dashboard PUBLIC shearjam_server PRIVATE PkgConfig::CPP_HTTPLIB)
