find_package(benchmark REQUIRED)
add_executable(tinviz_bench reference_bench.cpp)
target_link_libraries(tinviz_bench PRIVATE tinviz::reference benchmark::benchmark tinviz::warnings)
set_target_properties(tinviz_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
