# libFuzzer targets (clang only): `make fuzz` configures build-fuzz/ with
# -DSTRAPCAL_FUZZ=ON; the library is built with -fsanitize=fuzzer-no-link,
# address,undefined (top-level CMakeLists.txt) and each target links the
# libFuzzer driver. See docs/reliability.md.
foreach(target imu_csv table imu_tk session imu_model procedure calibration field_stream manifest)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE strapcal)
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
