#pragma once
// Writes volumes as TIFF files that Fiji and tinviz read back: an ImageJ hyperstack (all
// channels in one file, channel fastest, spacing in the ImageDescription and XResolution) or
// an OME-TIFF. Written to a temporary name and renamed, so a failed write leaves nothing.
// Used by `tinviz preprocess` and by the tests, which build their input files with it.
#include <cstdint>
#include <string>

#include "host/io/volume.h"

namespace tinviz {

void writeImageJHyperstack(const Volume& volume, const std::string& path);

// dimension_order is an OME DimensionOrder such as "XYCZT" or "XYZCT".
void writeOmeTiff(const Volume& volume, const std::string& path,
                  const std::string& dimension_order = "XYZCT");

// A 16-bit RGB image (width · height · 3 samples, row-major from the top-left), deflate-compressed:
// the --format tiff output of render. Written to `path` as given; the caller renames it into place.
void writeRgb16Tiff(const std::string& path, int width, int height, const std::uint16_t* rgb);

}  // namespace tinviz
