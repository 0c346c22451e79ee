# The Python module `strapcal` (docs/python.md): pybind11 bindings of the library plus a
# pure-Python package around them. Built when pybind11 (Debian pybind11-dev) and the Python
# of STRAPCAL_PYTHON (default /usr/bin/python3, the one with Debian's numpy) are found.
# The package is assembled in ${build}/python/strapcal, so tests import it with
# PYTHONPATH=${build}/python; cmake --install puts it in STRAPCAL_PYTHON_INSTALL_DIR.
set(Python3_EXECUTABLE ${STRAPCAL_PYTHON})
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
if(NOT Python3_FOUND)
  message(STATUS "strapcal: Python module not built (no Python development files for ${STRAPCAL_PYTHON})")
  return()
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "strapcal: Python module not built (pybind11 not found: apt-get install pybind11-dev)")
  return()
endif()
message(STATUS "strapcal: Python module for ${Python3_EXECUTABLE} (${Python3_VERSION})")

set(_pkg ${PROJECT_BINARY_DIR}/python/strapcal)
pybind11_add_module(strapcal_python MODULE ${CMAKE_CURRENT_SOURCE_DIR}/strapcal_module.cpp)
set_target_properties(strapcal_python PROPERTIES OUTPUT_NAME _strapcal LIBRARY_OUTPUT_DIRECTORY ${_pkg})
target_link_libraries(strapcal_python PRIVATE strapcal fmt::fmt)
target_compile_options(strapcal_python PRIVATE -Wall -Wextra)

file(GLOB _py_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/strapcal/*)
set(_py_copies)
foreach(_f ${_py_sources})
  get_filename_component(_n ${_f} NAME)
  add_custom_command(OUTPUT ${_pkg}/${_n} COMMAND ${CMAKE_COMMAND} -E copy ${_f} ${_pkg}/${_n} DEPENDS ${_f} VERBATIM)
  list(APPEND _py_copies ${_pkg}/${_n})
endforeach()
add_custom_target(strapcal_python_package ALL DEPENDS ${_py_copies})
add_dependencies(strapcal_python strapcal_python_package)

set(STRAPCAL_PYTHON_INSTALL_DIR
    ${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages
    CACHE PATH "Where cmake --install puts the Python package strapcal (relative to the prefix)")
install(TARGETS strapcal_python LIBRARY DESTINATION ${STRAPCAL_PYTHON_INSTALL_DIR}/strapcal)
install(FILES ${_py_sources} DESTINATION ${STRAPCAL_PYTHON_INSTALL_DIR}/strapcal)

if(STRAPCAL_BUILD_TESTS)
  # pytest through ctest: each test file is one ctest case, run by the same Python.
  file(GLOB _py_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py)
  foreach(_t ${_py_tests})
    get_filename_component(_n ${_t} NAME_WE)
    add_test(NAME python.${_n}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${_t})
    set_tests_properties(python.${_n} PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77
      ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1;PYTHONPATH=${PROJECT_BINARY_DIR}/python;STRAPCAL_CLI=$<TARGET_FILE:strapcal_cli>;STRAPCAL_SOURCE_DIR=${PROJECT_SOURCE_DIR};TMPDIR=${PROJECT_BINARY_DIR}/test_tmp")
  endforeach()
endif()
