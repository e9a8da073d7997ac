# shearjamd --http: the HTTP side (pytest with urllib: token rules, statuses, JSON, events, cancel,
# one daemon per port) and the pages in headless chromium (label browser; .ci/deps.sh --test).
if(TARGET shearjamd)
  set(env "SHEARJAMD=$<TARGET_FILE:shearjamd>;SHEARJAM_PROTO_PATH=${SHEARJAM_PYTHON_PROTO_DIR};PYTHONPATH=${CMAKE_SOURCE_DIR}/client/python;SHEARJAM_BUILD_DIR=${CMAKE_BINARY_DIR}")
  add_test(NAME dashboard_http
    COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/test_http.py)
  # Timeouts are hang detectors for a loaded 2-core machine, not speed criteria.
  set_tests_properties(dashboard_http PROPERTIES TIMEOUT 600 ENVIRONMENT "${env}")
  add_test(NAME dashboard_browser
    COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/test_browser.py)
  set_tests_properties(dashboard_browser PROPERTIES TIMEOUT 900 LABELS browser ENVIRONMENT "${env}")
endif()
