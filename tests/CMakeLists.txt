find_package(GTest REQUIRED)
find_package(rapidcheck REQUIRED)  # property_test.cpp
include(GoogleTest)
# One gtest executable from every tests/*_test.cpp; each TEST is a ctest case.
file(GLOB STRAPCAL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(strapcal_tests ${STRAPCAL_TEST_SOURCES})
target_link_libraries(strapcal_tests PRIVATE strapcal nlohmann_json::nlohmann_json fmt::fmt rapidcheck GTest::gtest_main)
target_link_libraries(strapcal_tests PRIVATE PkgConfig::HTTPLIB)  # serve_test.cpp: an HTTP client
# The recordings of tests/data/ (tests/data/README.md), unpacked and checked at configure time.
include(${PROJECT_SOURCE_DIR}/cmake/TestData.cmake)
set(STRAPCAL_TEST_DATA_DIR ${PROJECT_BINARY_DIR}/test_data)
strapcal_unpack_test_data(${CMAKE_CURRENT_SOURCE_DIR}/data/imu_tk_xsens.tar.xz
                          ${CMAKE_CURRENT_SOURCE_DIR}/data/imu_tk_xsens.sha256 ${STRAPCAL_TEST_DATA_DIR}/imu_tk_xsens)
# Tests keep their temporary files in the build folder too (TMPDIR), away from other builds.
set(STRAPCAL_TEST_TMPDIR ${PROJECT_BINARY_DIR}/test_tmp)
file(MAKE_DIRECTORY ${STRAPCAL_TEST_TMPDIR})
target_compile_definitions(strapcal_tests PRIVATE
  STRAPCAL_CLI="$<TARGET_FILE:strapcal_cli>"
  STRAPCAL_TEST_DATA_DIR="${STRAPCAL_TEST_DATA_DIR}"
  STRAPCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(strapcal_tests strapcal_cli)
gtest_discover_tests(strapcal_tests DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 900 ENVIRONMENT "TMPDIR=${STRAPCAL_TEST_TMPDIR}")

# Whole-program tests run in the main build only: a downstream project is not
# built with the sanitizers, and the browser test needs no second run.
if(NOT STRAPCAL_SANITIZE AND NOT STRAPCAL_TSAN)
  # find_package(strapcal) works after cmake --install.
  add_test(NAME InstalledPackageIsFoundByADownstreamProject
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install/run.sh ${PROJECT_BINARY_DIR})
  set_tests_properties(InstalledPackageIsFoundByADownstreamProject PROPERTIES TIMEOUT 300
                       ENVIRONMENT "TMPDIR=${STRAPCAL_TEST_TMPDIR}")

  # docs/theory.md ties each equation to a test: every file and TEST it names exists.
  find_package(Python3 COMPONENTS Interpreter QUIET)
  if(Python3_Interpreter_FOUND)
    add_test(NAME TheoryPageNamesOnlyTestsThatExist
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/docs/check_theory_refs.py ${PROJECT_SOURCE_DIR})
  endif()

  # The HTML report in headless Chromium (tests/browser/run.sh): skipped (exit 77) without Chromium or node.
  add_test(NAME ReportOpensInHeadlessChromium
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/browser/run.sh $<TARGET_FILE:strapcal_cli>
                   ${PROJECT_BINARY_DIR}/browser_test ${PROJECT_BINARY_DIR}/npm)
  set_tests_properties(ReportOpensInHeadlessChromium PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900
                       ENVIRONMENT "TMPDIR=${STRAPCAL_TEST_TMPDIR}" RESOURCE_LOCK strapcal_npm_playwright)

  # strapcal serve in headless Chromium (tests/browser/serve_run.sh): skipped (exit 77) without Chromium or node.
  add_test(NAME ServeWalksABest6SessionInHeadlessChromium
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/browser/serve_run.sh $<TARGET_FILE:strapcal_cli>
                   ${PROJECT_BINARY_DIR}/serve_browser_test ${PROJECT_BINARY_DIR}/npm)
  # Both browser tests may npm-install playwright-core into the same prefix: one at a time.
  set_tests_properties(ServeWalksABest6SessionInHeadlessChromium PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900
                       ENVIRONMENT "TMPDIR=${STRAPCAL_TEST_TMPDIR}" RESOURCE_LOCK strapcal_npm_playwright)
endif()

# ThreadSanitizer (make tsan): only the multi-threaded tests, in their own executable.
if(STRAPCAL_TSAN)
  add_executable(strapcal_allan_tests ${CMAKE_CURRENT_SOURCE_DIR}/allan_test.cpp ${CMAKE_CURRENT_SOURCE_DIR}/batch_test.cpp
                                    ${CMAKE_CURRENT_SOURCE_DIR}/reader_test.cpp ${CMAKE_CURRENT_SOURCE_DIR}/parallel_test.cpp
                                    ${CMAKE_CURRENT_SOURCE_DIR}/rotation_integration_test.cpp
                                    ${CMAKE_CURRENT_SOURCE_DIR}/static_detector_test.cpp
                                    ${CMAKE_CURRENT_SOURCE_DIR}/mean_covariance_test.cpp)
  target_link_libraries(strapcal_allan_tests PRIVATE strapcal nlohmann_json::nlohmann_json fmt::fmt GTest::gtest_main)
  target_compile_definitions(strapcal_allan_tests PRIVATE
    STRAPCAL_CLI="$<TARGET_FILE:strapcal_cli>" STRAPCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    STRAPCAL_TEST_DATA_DIR="${STRAPCAL_TEST_DATA_DIR}")
  add_dependencies(strapcal_allan_tests strapcal_cli)
endif()
