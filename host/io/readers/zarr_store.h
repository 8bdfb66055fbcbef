#pragma once
// An OME-Zarr store (NGFF 0.4): a folder whose `.zattrs` names, under "multiscales", the
// zarr v2 arrays of its resolution levels, their axes (t, c, and two or three space axes, in
// that order) and their scales. Level 0 (full resolution) is loaded, first time point, one
// channel per index of the c axis; the other levels are recorded with the input
// (InputDescription::levels) for the level-of-detail pyramid (docs/ome-zarr.md).
#include <string>

#include "host/io/readers/stack_builder.h"

namespace tinviz::readers {

// Whether a folder is a zarr store (it holds `.zattrs`, `.zgroup` or `.zarray`) rather than a
// series of section images.
bool isZarrStore(const std::string& folder);

void readZarrStore(const std::string& store, StackBuilder& builder);

}  // namespace tinviz::readers
