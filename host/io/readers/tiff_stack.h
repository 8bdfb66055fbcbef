#pragma once
// A stack stored in one TIFF file, of whichever layout (tiff_layout.h).
#include <string>

#include "host/io/readers/stack_builder.h"

namespace tinviz::readers {

void readTiffStack(const std::string& path, StackBuilder& builder);

}  // namespace tinviz::readers
