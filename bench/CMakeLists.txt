# The frame-time benchmark behind `tinviz bench`.
add_library(tinviz_bench frame_benchmark.cpp)
add_library(tinviz::bench ALIAS tinviz_bench)
target_link_libraries(tinviz_bench PUBLIC tinviz::opencl_renderer tinviz::reference PRIVATE tinviz::warnings)
