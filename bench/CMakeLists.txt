file(GLOB STRAPCAL_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_benchmark.cpp)
foreach(src ${STRAPCAL_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE strapcal benchmark::benchmark benchmark::benchmark_main)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endforeach()

# Study programs (plain main): larger runs that print the figures docs quote.
file(GLOB STRAPCAL_STUDY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_study.cpp)
foreach(src ${STRAPCAL_STUDY_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE strapcal)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endforeach()
# Studies that simulate the tests' sessions share their headers (tests/multi_pose_sim.hpp).
target_include_directories(gsens_sigma_study PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(gsens_sigma_study PRIVATE STRAPCAL_CLI="$<TARGET_FILE:strapcal_cli>")
# bench/correlated_sigma_study and rest_noise_study simulate through tests/simulated_session.hpp.
target_include_directories(correlated_sigma_study PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_include_directories(rest_noise_study PRIVATE ${PROJECT_SOURCE_DIR}/tests)
