# tinviz::io — volumes and the loaders/writers of confocal stacks: stack_loader.cpp dispatches
# each input to a reader in io/readers/ (one file per format).
add_library(tinviz_io
  io/volume.cpp
  io/png_io.cpp
  io/stack_loader.cpp
  io/readers/stack_builder.cpp
  io/readers/metadata_text.cpp
  io/readers/sample_mapping.cpp
  io/readers/tiff_pages.cpp
  io/readers/tiff_stack.cpp
  io/readers/parallel_planes.cpp
  io/readers/imagej_layout.cpp
  io/readers/ome_layout.cpp
  io/readers/tifffile_layout.cpp
  io/readers/plain_tiff_layout.cpp
  io/readers/section_series.cpp
  io/readers/zarr_store.cpp
  io/tiff_writer.cpp
  io/tiff_messages.cpp
)
add_library(tinviz::io ALIAS tinviz_io)
target_include_directories(tinviz_io PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(tinviz_io
  PUBLIC fmt::fmt
  PRIVATE tinviz::warnings PNG::PNG TIFF::TIFF pugixml::pugixml spdlog::spdlog nlohmann_json::nlohmann_json
    ZLIB::ZLIB PkgConfig::blosc PkgConfig::zstd)

# tinviz::host — everything a renderer needs, by layer: scene/ (scenes, cameras, paths,
# transfer functions, the demo phantom), accel/ (bricks, flags, distance field), preprocess/
# (the reference pre-processing), views/ (overview and histogram plots), io/image_io (images),
# oiio/oiio_module_loader (finds and loads the OpenImageIO module below on first use).
add_library(tinviz_host
  io/image_io.cpp
  oiio/oiio_module_loader.cpp
  scene/phantom.cpp
  scene/scene.cpp
  scene/scene_json.cpp
  scene/json_input.cpp
  scene/camera.cpp
  scene/camera_path.cpp
  scene/clip_settings.cpp
  scene/transfer_function.cpp
  accel/acceleration.cpp
  accel/reachable_entries.cpp
  accel/pyramid.cpp
  sampling/adaptive_sampling.cpp
  preprocess/preprocess.cpp
  views/overview.cpp
  views/histogram_plot.cpp
  views/label_font.cpp
)
add_library(tinviz::host ALIAS tinviz_host)
target_link_libraries(tinviz_host
  PUBLIC tinviz::io tinviz::shared fmt::fmt nlohmann_json::nlohmann_json
  PRIVATE tinviz::warnings tinviz::fp spdlog::spdlog Freetype::Freetype Threads::Threads ${CMAKE_DL_LIBS})
# Where the installed module sits, relative to the installed executable's folder.
set_source_files_properties(oiio/oiio_module_loader.cpp PROPERTIES COMPILE_DEFINITIONS
  TINVIZ_MODULE_DIR="../${CMAKE_INSTALL_LIBDIR}/tinviz")

# libtinviz_oiio.so — every use of OpenImageIO, behind host/oiio/oiio_module.h and loaded with
# dlopen: its ~265-library closure stays out of the executable's start-up. It lands beside
# build/tinviz, where the loader looks first; installed to <prefix>/lib/tinviz.
add_library(tinviz_oiio MODULE oiio/oiio_module.cpp)
target_include_directories(tinviz_oiio PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(tinviz_oiio PRIVATE tinviz::warnings PkgConfig::OpenImageIO)
set_target_properties(tinviz_oiio PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
install(TARGETS tinviz_oiio LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/tinviz)

# Generates OUTPUT, a C++ file whose function tinviz::FUNCTION() returns the text of each of
# the FILES by name (cmake/embed_files.cmake), regenerated when any of them changes.
function(tinviz_embed_files output function)
  add_custom_command(
    OUTPUT ${output}
    COMMAND ${CMAKE_COMMAND} "-DFILES=${ARGN}" -DOUTPUT=${output} -DFUNCTION=${function}
            -P ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
    DEPENDS ${ARGN} ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
    COMMENT "Embedding ${function}"
    VERBATIM)
endfunction()

# tinviz::opencl_renderer — the OpenCL host layer and the renderer that drives kernels/.
set(TINVIZ_KERNEL_FILES
  ${CMAKE_SOURCE_DIR}/kernels/tinviz_shared.h
  ${CMAKE_SOURCE_DIR}/kernels/raycast.cl
  ${CMAKE_SOURCE_DIR}/kernels/raycast_packet.cl
  ${CMAKE_SOURCE_DIR}/kernels/preprocess.cl)
tinviz_embed_files(${CMAKE_CURRENT_BINARY_DIR}/embedded_kernels.cpp embeddedKernelFiles ${TINVIZ_KERNEL_FILES})
add_library(tinviz_opencl_renderer
  opencl/opencl_error.cpp
  opencl/devices.cpp
  opencl/program_cache.cpp
  opencl/brick_cache.cpp
  opencl/opencl_renderer.cpp
  opencl/opencl_preprocessor.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/embedded_kernels.cpp)
add_library(tinviz::opencl_renderer ALIAS tinviz_opencl_renderer)
target_link_libraries(tinviz_opencl_renderer
  PUBLIC tinviz::host tinviz::opencl
  PRIVATE tinviz::warnings spdlog::spdlog)

# tinviz::session — the per-frame pipeline (load, pre-process, resolve, render) behind one
# object, over a backend interface; what every CLI command and the viewer drive.
add_library(tinviz_session
  session/animation.cpp
  session/movie.cpp
  session/run_program.cpp
  session/backend.cpp
  session/session.cpp
  session/load_progress.cpp
  session/volume_info.cpp)
add_library(tinviz::session ALIAS tinviz_session)
target_link_libraries(tinviz_session
  PUBLIC tinviz::host
  PRIVATE tinviz::warnings tinviz::opencl_renderer tinviz::reference spdlog::spdlog)

# tinviz::viewer — `tinviz view`: the HTTP server (cpp-httplib), its render worker and the
# page, embedded from viewer/page/ like the kernels.
set(TINVIZ_PAGE_FILES
  ${CMAKE_CURRENT_SOURCE_DIR}/viewer/page/index.html
  ${CMAKE_CURRENT_SOURCE_DIR}/viewer/page/viewer.js
  ${CMAKE_CURRENT_SOURCE_DIR}/viewer/page/viewer.css)
tinviz_embed_files(${CMAKE_CURRENT_BINARY_DIR}/embedded_page.cpp embeddedPageFiles ${TINVIZ_PAGE_FILES})
add_library(tinviz_viewer
  viewer/render_worker.cpp
  viewer/viewer.cpp
  viewer/viewer_server.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/embedded_page.cpp)
add_library(tinviz::viewer ALIAS tinviz_viewer)
target_link_libraries(tinviz_viewer
  PUBLIC tinviz::session
  PRIVATE tinviz::warnings PkgConfig::httplib Threads::Threads spdlog::spdlog)
