# The Python module `tinviz`: tinviz/_core (pybind11, src/bindings.cpp) over the session
# library, and the pure-Python package around it (tinviz/*.py: type hints, docstrings).
#
# The interpreter is found explicitly: the python3 first on PATH may be one without numpy (a
# pyenv shim, say), and the module only loads into the interpreter it was built for. Debian's
# /usr/bin/python3 is the default; scikit-build-core (`pip install .`) passes its own.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.10 CONFIG REQUIRED)

# The package is assembled in build/python/tinviz/ so that tests import it with
# PYTHONPATH=build/python, exactly as installed.
set(TINVIZ_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/tinviz)
# NO_EXTRAS: no link-time optimisation, which only slowed the link here (the libraries it
# links are not LTO objects) on a 2-core machine.
pybind11_add_module(tinviz_python_core NO_EXTRAS src/bindings.cpp)
target_link_libraries(tinviz_python_core PRIVATE tinviz::session tinviz::warnings spdlog::spdlog)
target_include_directories(tinviz_python_core PRIVATE ${CMAKE_SOURCE_DIR})
set_target_properties(tinviz_python_core PROPERTIES OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${TINVIZ_PYTHON_PACKAGE_DIR})

set(TINVIZ_PYTHON_SOURCES __init__.py napari_widget.py napari.yaml py.typed)
foreach(file ${TINVIZ_PYTHON_SOURCES})
  configure_file(tinviz/${file} ${TINVIZ_PYTHON_PACKAGE_DIR}/${file} COPYONLY)
endforeach()
# The OpenImageIO module (EXR, GIF, mosaic labels need it) beside _core, where the package
# tells the library to look (the library's own search starts at the executable, python3).
add_custom_command(TARGET tinviz_python_core POST_BUILD
  COMMAND ${CMAKE_COMMAND} -E copy_if_different $<TARGET_FILE:tinviz_oiio> ${TINVIZ_PYTHON_PACKAGE_DIR}/
  VERBATIM)
add_dependencies(tinviz_python_core tinviz_oiio)

install(TARGETS tinviz_python_core LIBRARY DESTINATION tinviz COMPONENT python)
install(TARGETS tinviz_oiio LIBRARY DESTINATION tinviz COMPONENT python)
foreach(file ${TINVIZ_PYTHON_SOURCES})
  install(FILES tinviz/${file} DESTINATION tinviz COMPONENT python)
endforeach()

# The interpreter the module was built for, for its tests (tests/CMakeLists.txt).
set(TINVIZ_PYTHON_EXECUTABLE ${Python_EXECUTABLE} CACHE INTERNAL "The Python the module is built for")
