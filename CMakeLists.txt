cmake_minimum_required(VERSION 3.25)
project(strapcal VERSION 0.1.0 LANGUAGES CXX)

# Behave as a sub-project when added with add_subdirectory (Sophus style).
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(STRAPCAL_TOP_LEVEL ON)
else()
  set(STRAPCAL_TOP_LEVEL OFF)
endif()

option(STRAPCAL_BUILD_TESTS "Build the tests" ${STRAPCAL_TOP_LEVEL})
option(STRAPCAL_BUILD_BENCH "Build the benchmarks" ${STRAPCAL_TOP_LEVEL})
option(STRAPCAL_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(STRAPCAL_TSAN "Build with ThreadSanitizer" OFF)
option(STRAPCAL_FUZZ "Build the libFuzzer targets in fuzz/ (clang; ASan + UBSan)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

if(STRAPCAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(STRAPCAL_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
if(STRAPCAL_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)

file(GLOB STRAPCAL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp)
add_library(strapcal ${STRAPCAL_SOURCES})
# The reader's parse loops are short branches: keep them off 32-byte boundaries (Intel's JCC
# erratum microcode otherwise costs them up to ~10 %, depending on where the linker puts them).
set_source_files_properties(${PROJECT_SOURCE_DIR}/src/reader.cpp PROPERTIES COMPILE_OPTIONS
                            "$<$<CXX_COMPILER_ID:GNU>:-Wa,-mbranches-within-32B-boundaries>")
add_library(strapcal::strapcal ALIAS strapcal)
target_include_directories(strapcal PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(strapcal PUBLIC Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json fmt::fmt Threads::Threads)
target_compile_options(strapcal PRIVATE -Wall -Wextra -Wpedantic)
set_target_properties(strapcal PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The HTML report (src/report.cpp) inlines the uPlot charting library (MIT). It is not kept in
# the repository: the build fetches it from the npm registry into ${build}/npm and generates
# ${build}/generated/strapcal/uplot_assets.hpp from it. Without npm (or network) the build fails
# with a message; -DSTRAPCAL_UPLOT_DIST=<dir> uses a local uPlot dist/ directory instead.
set(STRAPCAL_UPLOT_VERSION 1.6.32 CACHE STRING "uPlot version fetched from npm for strapcal report")
set(STRAPCAL_UPLOT_DIST "" CACHE PATH "Directory holding uPlot.iife.min.js and uPlot.min.css (skips npm)")
find_program(STRAPCAL_NPM npm)
if(STRAPCAL_UPLOT_DIST)
  set(_uplot_dist ${STRAPCAL_UPLOT_DIST})
  set(_uplot_fetch OFF)
else()
  set(_uplot_fetch ON)
  set(_uplot_dist ${PROJECT_BINARY_DIR}/npm/node_modules/uplot/dist)
  if(NOT STRAPCAL_NPM AND NOT EXISTS ${_uplot_dist}/uPlot.iife.min.js)
    message(FATAL_ERROR "strapcal: npm not found. The HTML report (strapcal report) inlines the uPlot charting "
            "library, fetched from the npm registry at build time. Install npm (scripts/setup.sh does) or "
            "configure with -DSTRAPCAL_UPLOT_DIST=<directory holding uPlot.iife.min.js and uPlot.min.css>.")
  endif()
endif()
set(_uplot_header ${PROJECT_BINARY_DIR}/generated/strapcal/uplot_assets.hpp)
file(WRITE ${PROJECT_BINARY_DIR}/generated/uplot_source.txt.in "${STRAPCAL_UPLOT_VERSION} ${_uplot_dist}\n")
configure_file(${PROJECT_BINARY_DIR}/generated/uplot_source.txt.in ${PROJECT_BINARY_DIR}/generated/uplot_source.txt
               COPYONLY)
add_custom_command(OUTPUT ${_uplot_header}
  COMMAND ${CMAKE_COMMAND} -DFETCH=${_uplot_fetch} -DNPM=${STRAPCAL_NPM} -DPREFIX=${PROJECT_BINARY_DIR}/npm
          -DVERSION=${STRAPCAL_UPLOT_VERSION} -DDIST=${_uplot_dist} -DOUT=${_uplot_header}
          -P ${PROJECT_SOURCE_DIR}/cmake/EmbedUplot.cmake
  DEPENDS ${PROJECT_SOURCE_DIR}/cmake/EmbedUplot.cmake ${PROJECT_BINARY_DIR}/generated/uplot_source.txt
  COMMENT "Fetching uPlot ${STRAPCAL_UPLOT_VERSION} (npm) and embedding it for strapcal report"
  VERBATIM)
target_sources(strapcal PRIVATE ${_uplot_header})
target_include_directories(strapcal PRIVATE ${PROJECT_BINARY_DIR}/generated)

# The command-line tool: apps/strapcal.cpp dispatches to apps/cmd_*.cpp.
file(GLOB STRAPCAL_APP_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/*.cpp)
add_executable(strapcal_cli ${STRAPCAL_APP_SOURCES})
set_target_properties(strapcal_cli PROPERTIES OUTPUT_NAME strapcal RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_include_directories(strapcal_cli PRIVATE ${PROJECT_SOURCE_DIR}/apps)
target_link_libraries(strapcal_cli PRIVATE strapcal nlohmann_json::nlohmann_json fmt::fmt)
target_compile_options(strapcal_cli PRIVATE -Wall -Wextra)
# strapcal serve (apps/cmd_serve.cpp): cpp-httplib from Debian (libcpp-httplib-dev), a compiled library.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
target_link_libraries(strapcal_cli PRIVATE PkgConfig::HTTPLIB)

if(STRAPCAL_TOP_LEVEL)
  include(GNUInstallDirs)
  include(CMakePackageConfigHelpers)
  install(TARGETS strapcal EXPORT strapcalTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(TARGETS strapcal_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(DIRECTORY include/strapcal DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT strapcalTargets NAMESPACE strapcal:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/strapcal)
  configure_package_config_file(cmake/strapcalConfig.cmake.in ${PROJECT_BINARY_DIR}/strapcalConfig.cmake
                                INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/strapcal)
  write_basic_package_version_file(${PROJECT_BINARY_DIR}/strapcalConfigVersion.cmake COMPATIBILITY SameMinorVersion)
  install(FILES ${PROJECT_BINARY_DIR}/strapcalConfig.cmake ${PROJECT_BINARY_DIR}/strapcalConfigVersion.cmake
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/strapcal)
endif()

# The Python module (python/CMakeLists.txt): built when pybind11 and this Python are found.
option(STRAPCAL_BUILD_PYTHON "Build the Python module when pybind11 and Python are found" ${STRAPCAL_TOP_LEVEL})
set(STRAPCAL_PYTHON /usr/bin/python3 CACHE FILEPATH "Python the module is built for (it needs numpy)")

if(STRAPCAL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(examples)
endif()
if(STRAPCAL_BUILD_PYTHON AND NOT STRAPCAL_FUZZ AND NOT STRAPCAL_SANITIZE AND NOT STRAPCAL_TSAN)
  add_subdirectory(python)
endif()
if(STRAPCAL_FUZZ)
  add_subdirectory(fuzz)
endif()
if(STRAPCAL_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()
