# libFuzzer targets (TINVIZ_FUZZ=ON, clang): every parser of untrusted input, fed bytes until
# it crashes, leaks, hangs or runs out of memory. The top-level CMakeLists.txt compiles every
# library with ASan, UBSan and -fsanitize=fuzzer-no-link; here only the executables link
# libFuzzer's main. scripts/fuzz.sh builds and runs them; docs/reliability.md says how.
function(tinviz_add_fuzzer name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARGN} tinviz::warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

tinviz_add_fuzzer(fuzz_stack_loader stack_loader_fuzzer.cpp tinviz::io spdlog::spdlog)
tinviz_add_fuzzer(fuzz_scene scene_fuzzer.cpp tinviz::host spdlog::spdlog)
tinviz_add_fuzzer(fuzz_camera_path camera_path_fuzzer.cpp tinviz::host spdlog::spdlog)
tinviz_add_fuzzer(fuzz_scene_patch scene_patch_fuzzer.cpp tinviz::host spdlog::spdlog)
tinviz_add_fuzzer(fuzz_zarr_store zarr_store_fuzzer.cpp tinviz::host spdlog::spdlog)

# Writes the TIFF seeds of corpus/stack_loader (run by scripts/make-fuzz-seeds.sh, not by
# the fuzz run: the seeds are committed). A plain program, not a fuzzer.
add_executable(make_fuzz_seeds make_seeds.cpp)
target_link_libraries(make_fuzz_seeds PRIVATE tinviz::io TIFF::TIFF tinviz::warnings)
target_include_directories(make_fuzz_seeds PRIVATE ${CMAKE_SOURCE_DIR})
