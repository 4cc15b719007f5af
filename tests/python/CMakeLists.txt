# The Python module's tests (pytest, Debian's python3-pytest), run by ctest with the module of
# this build tree on PYTHONPATH.
if(BANYAN_PYTHON)
  add_test(NAME test_python
           COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(test_python PROPERTIES LABELS python TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;BANYAN_SOURCE_DIR=${CMAKE_SOURCE_DIR};BANYAN_SCRATCH=${CMAKE_BINARY_DIR}/test_scratch/python")
endif()
