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

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)

file(GLOB STRAPCAL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp)
add_library(strapcal ${STRAPCAL_SOURCES})
add_library(strapcal::strapcal ALIAS strapcal)
target_include_directories(strapcal PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(strapcal PUBLIC Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json fmt::fmt Threads::Threads)
target_compile_options(strapcal PRIVATE -Wall -Wextra -Wpedantic)
set_target_properties(strapcal PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The command-line tool: apps/strapcal.cpp dispatches to apps/cmd_*.cpp.
file(GLOB STRAPCAL_APP_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/*.cpp)
add_executable(strapcal_cli ${STRAPCAL_APP_SOURCES})
set_target_properties(strapcal_cli PROPERTIES OUTPUT_NAME strapcal RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_include_directories(strapcal_cli PRIVATE ${PROJECT_SOURCE_DIR}/apps)
target_link_libraries(strapcal_cli PRIVATE strapcal nlohmann_json::nlohmann_json fmt::fmt)
target_compile_options(strapcal_cli PRIVATE -Wall -Wextra)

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

if(STRAPCAL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(examples)
endif()
if(STRAPCAL_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()
