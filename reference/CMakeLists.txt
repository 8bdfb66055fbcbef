# The scalar reference caster: the oracle every kernel is checked against.
add_library(tinviz_reference reference_caster.cpp)
add_library(tinviz::reference ALIAS tinviz_reference)
target_link_libraries(tinviz_reference PUBLIC tinviz::host PRIVATE tinviz::warnings tinviz::fp)
