find_package(GTest REQUIRED)
include(GoogleTest)

# The real confocal stacks live beside the project, never inside it; tests that need them
# skip with a message when the folder is absent.
set(TINVIZ_SHARED_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Real confocal stacks")

function(tinviz_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main tinviz::warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    TINVIZ_SHARED_DATA_DIR="${TINVIZ_SHARED_DATA_DIR}"
    TINVIZ_CLI_PATH="$<TARGET_FILE:tinviz>"
    TINVIZ_TEST_TMP_DIR="${CMAKE_BINARY_DIR}/test-tmp")
  # Tests may run the CLI: it must be built first.
  add_dependencies(${name} tinviz)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endfunction()

tinviz_add_test(loader_test SOURCES loader_test.cpp LIBS tinviz::io TIFF::TIFF PkgConfig::OpenImageIO)
tinviz_add_test(acceleration_test SOURCES acceleration_test.cpp LIBS tinviz::host)
tinviz_add_test(histogram_plot_test SOURCES histogram_plot_test.cpp LIBS tinviz::host)
tinviz_add_test(transfer_function_test SOURCES transfer_function_test.cpp LIBS tinviz::host)
tinviz_add_test(camera_path_test SOURCES camera_path_test.cpp LIBS tinviz::host)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/reference_test.cpp)
  tinviz_add_test(reference_test SOURCES shared_math_test.cpp camera_test.cpp reference_test.cpp
    LIBS tinviz::reference)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.cpp)
  tinviz_add_test(cli_test SOURCES cli_test.cpp image_compare.cpp LIBS tinviz::host TIFF::TIFF nlohmann_json::nlohmann_json)
endif()
tinviz_add_test(opencl_test SOURCES opencl_test.cpp image_compare.cpp
  LIBS tinviz::opencl_renderer tinviz::reference)
tinviz_add_test(preprocess_test SOURCES preprocess_test.cpp LIBS tinviz::opencl_renderer)
tinviz_add_test(animate_test SOURCES animate_test.cpp LIBS tinviz::host PkgConfig::OpenImageIO)
