# tinviz::io — volumes and the loaders/writers of confocal stacks.
add_library(tinviz_io
  volume.cpp
  stack_loader.cpp
  tiff_writer.cpp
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
  camera.cpp
  image_io.cpp
)
add_library(tinviz::host ALIAS tinviz_host)
target_link_libraries(tinviz_host
  PUBLIC tinviz::io tinviz::shared fmt::fmt PkgConfig::OpenImageIO nlohmann_json::nlohmann_json
  PRIVATE tinviz::warnings tinviz::fp spdlog::spdlog)
