add_executable(tinviz main.cpp view_command.cpp render_command.cpp animate_command.cpp info_command.cpp histogram_command.cpp preprocess_command.cpp devices_command.cpp bench_command.cpp)
target_link_libraries(tinviz PRIVATE tinviz::session tinviz::viewer tinviz::bench
  CLI11::CLI11 spdlog::spdlog
  tinviz::warnings)
# The CLI lands at build/tinviz, where the README says it is, beside the OpenImageIO module it
# loads on demand (not linked: building tinviz builds the module too).
set_target_properties(tinviz PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
add_dependencies(tinviz tinviz_oiio)
install(TARGETS tinviz RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
