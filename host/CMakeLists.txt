# tinviz::io — volumes and the loaders/writers of confocal stacks.
add_library(tinviz_io
  volume.cpp
  stack_loader.cpp
  tiff_writer.cpp
  tiff_messages.cpp
)
add_library(tinviz::io ALIAS tinviz_io)
target_include_directories(tinviz_io PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(tinviz_io
  PUBLIC fmt::fmt
  PRIVATE tinviz::warnings PkgConfig::OpenImageIO TIFF::TIFF pugixml::pugixml spdlog::spdlog)

# tinviz::host — scenes, cameras, the demo phantom, images: everything a renderer needs.
add_library(tinviz_host
  phantom.cpp
  scene.cpp
  json_input.cpp
  camera.cpp
  camera_path.cpp
  image_io.cpp
  overview.cpp
  acceleration.cpp
  preprocess.cpp
  transfer_function.cpp
  histogram_plot.cpp
)
add_library(tinviz::host ALIAS tinviz_host)
target_link_libraries(tinviz_host
  PUBLIC tinviz::io tinviz::shared fmt::fmt PkgConfig::OpenImageIO nlohmann_json::nlohmann_json
  PRIVATE tinviz::warnings tinviz::fp spdlog::spdlog)

# tinviz::opencl_renderer — the OpenCL host layer and the renderer that drives kernels/.
set(TINVIZ_KERNEL_FILES
  ${CMAKE_SOURCE_DIR}/kernels/tinviz_shared.h
  ${CMAKE_SOURCE_DIR}/kernels/raycast.cl
  ${CMAKE_SOURCE_DIR}/kernels/preprocess.cl)
set(TINVIZ_EMBEDDED_KERNELS ${CMAKE_CURRENT_BINARY_DIR}/embedded_kernels.cpp)
add_custom_command(
  OUTPUT ${TINVIZ_EMBEDDED_KERNELS}
  COMMAND ${CMAKE_COMMAND} "-DFILES=${TINVIZ_KERNEL_FILES}" -DOUTPUT=${TINVIZ_EMBEDDED_KERNELS}
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${TINVIZ_KERNEL_FILES} ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels"
  VERBATIM)
add_library(tinviz_opencl_renderer
  opencl/opencl_error.cpp
  opencl/devices.cpp
  opencl/program_cache.cpp
  opencl/opencl_renderer.cpp
  opencl/opencl_preprocessor.cpp
  ${TINVIZ_EMBEDDED_KERNELS})
add_library(tinviz::opencl_renderer ALIAS tinviz_opencl_renderer)
target_link_libraries(tinviz_opencl_renderer
  PUBLIC tinviz::host tinviz::opencl
  PRIVATE tinviz::warnings spdlog::spdlog)
