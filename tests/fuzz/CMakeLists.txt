# Fuzz harnesses of the untrusted-input parsers (issue 7, "Bad input"):
#   fuzz_state      native state / checkpoint decoding (core/codec)
#   fuzz_lammps     LAMMPS data import (core/codec)
#   fuzz_spec       binary JobSpec -> the daemon's validation/canonicalisation (server/convert.cc)
#   fuzz_json_spec  JSON spec file (the CLI's --spec) -> the same validation
#
# -DSHEARJAM_FUZZ=ON (clang++ only, in its own build directory; tests/fuzz/run_fuzzers.sh does it):
#   libFuzzer executables with ASan + UBSan, and the libraries they exercise instrumented too.
# Otherwise (the normal g++ build): each harness is linked with replay_main.cc and ctest replays
#   the seed corpus and the regression inputs through it (label fuzz-smoke).
option(SHEARJAM_FUZZ "Build the libFuzzer targets with ASan/UBSan (needs CMAKE_CXX_COMPILER=clang++)" OFF)

set(fuzz_sanitizers -fsanitize=address,undefined -fno-sanitize-recover=undefined)
if(SHEARJAM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SHEARJAM_FUZZ=ON needs clang++ (libFuzzer); configure a separate build dir with "
                        "-DCMAKE_CXX_COMPILER=clang++")
  endif()
  # The code under test is instrumented too (coverage for libFuzzer, ASan/UBSan checks); these
  # options come after the libraries' own -O3/-O2, so -O1 wins.
  set(fuzz_lib_flags ${fuzz_sanitizers} -fsanitize=fuzzer-no-link -O1 -g -fno-omit-frame-pointer)
  foreach(lib dem_core dem_protocols dem_codec shearjam_proto)
    target_compile_options(${lib} PRIVATE ${fuzz_lib_flags})
  endforeach()
endif()

# server/convert.cc alone (the daemon library would drag in gRPC services, SQLite, spdlog).
add_library(shearjam_fuzz_convert STATIC ${PROJECT_SOURCE_DIR}/server/convert.cc)
target_include_directories(shearjam_fuzz_convert PUBLIC ${PROJECT_SOURCE_DIR}/server)
target_link_libraries(shearjam_fuzz_convert PUBLIC shearjam_proto dem_protocols dem_core)
if(SHEARJAM_FUZZ)
  target_compile_options(shearjam_fuzz_convert PRIVATE ${fuzz_lib_flags})
endif()

set(fuzz_targets state lammps spec json_spec)

function(shearjam_fuzz_link target name)
  if(name STREQUAL "state" OR name STREQUAL "lammps")
    target_link_libraries(${target} PRIVATE dem_codec dem_core)
  else()
    target_link_libraries(${target} PRIVATE shearjam_fuzz_convert)
  endif()
endfunction()

# The seed generator (both builds): writes <dir>/{state,lammps,spec,json_spec}/seed_*.
add_executable(fuzz_make_seeds make_seeds.cc)
target_link_libraries(fuzz_make_seeds PRIVATE dem_codec dem_protocols dem_core shearjam_proto)
if(SHEARJAM_FUZZ)
  target_compile_options(fuzz_make_seeds PRIVATE ${fuzz_sanitizers} -O1 -g)
  target_link_options(fuzz_make_seeds PRIVATE ${fuzz_sanitizers})
endif()

if(SHEARJAM_FUZZ)
  foreach(name ${fuzz_targets})
    add_executable(fuzz_${name} fuzz_${name}.cc)
    shearjam_fuzz_link(fuzz_${name} ${name})
    target_compile_options(fuzz_${name} PRIVATE ${fuzz_sanitizers} -fsanitize=fuzzer -O1 -g -fno-omit-frame-pointer)
    target_link_options(fuzz_${name} PRIVATE ${fuzz_sanitizers} -fsanitize=fuzzer)
  endforeach()
  add_custom_target(fuzz_all)
  foreach(name ${fuzz_targets})
    add_dependencies(fuzz_all fuzz_${name})
  endforeach()
  add_dependencies(fuzz_all fuzz_make_seeds)
else()
  # Replay of the seeds and the regression inputs, without libFuzzer.
  set(corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus)
  add_test(NAME fuzz_smoke_seeds COMMAND fuzz_make_seeds ${corpus})
  set_tests_properties(fuzz_smoke_seeds PROPERTIES FIXTURES_SETUP fuzz_seeds LABELS fuzz-smoke)
  foreach(name ${fuzz_targets})
    add_executable(fuzz_replay_${name} fuzz_${name}.cc replay_main.cc)
    shearjam_fuzz_link(fuzz_replay_${name} ${name})
    set(inputs ${corpus}/${name})
    if(IS_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
      list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    endif()
    add_test(NAME fuzz_smoke_${name} COMMAND fuzz_replay_${name} ${inputs})
    set_tests_properties(fuzz_smoke_${name} PROPERTIES LABELS fuzz-smoke TIMEOUT 60 FIXTURES_REQUIRED fuzz_seeds)
  endforeach()
endif()

# Regression tests of the inputs the fuzzers showed to break a promise, in the normal
# GoogleTest suite: the codec's in tests/core/test_codec_regressions.cc (with the codec's other
# tests), the daemon validation's here.
set(codec_regressions ${CMAKE_CURRENT_SOURCE_DIR}/../core/test_codec_regressions.cc)
if(NOT SHEARJAM_FUZZ)
  add_executable(test_codec_regressions ${codec_regressions})
  target_link_libraries(test_codec_regressions PRIVATE GTest::gtest_main dem_codec dem_core)
  target_compile_definitions(test_codec_regressions PRIVATE
    SHEARJAM_FUZZ_REGRESSIONS="${CMAKE_CURRENT_SOURCE_DIR}/regressions")
  gtest_discover_tests(test_codec_regressions DISCOVERY_TIMEOUT 30 PROPERTIES LABELS "fuzz-smoke")
  add_executable(test_convert_regressions test_convert_regressions.cc)
  target_link_libraries(test_convert_regressions PRIVATE GTest::gtest_main shearjam_fuzz_convert)
  gtest_discover_tests(test_convert_regressions DISCOVERY_TIMEOUT 30 PROPERTIES LABELS "fuzz-smoke")
endif()
