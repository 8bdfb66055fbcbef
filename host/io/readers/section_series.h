#pragma once
// A channel given as a folder, or a glob pattern such as "sec_*.tif", of numbered
// single-section TIFF or PNG images, taken in natural numeric order of their names.
#include <string>

#include "host/io/readers/stack_builder.h"

namespace tinviz::readers {

// Whether an input that names no file is meant as a pattern.
bool hasGlobCharacters(const std::string& input);

void readSectionSeries(const std::string& input, bool is_folder, StackBuilder& builder);

}  // namespace tinviz::readers
