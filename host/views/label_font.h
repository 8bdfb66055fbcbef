#pragma once
// Text for the mosaic's labels through FreeType directly. The mosaic is part of every render,
// so its labels must not need the OpenImageIO module (host/oiio/oiio_module.h); the histogram
// plots, opt-in, keep OpenImageIO's text.
#include <array>
#include <string>

#include "host/io/image_io.h"

namespace tinviz {

// Draws UTF-8 `text` in DejaVu Sans, `pixel_size` pixels high, its baseline starting at (x, y),
// blended over the image by glyph coverage (what OpenImageIO's render_text does) and clipped.
// Returns false, drawing nothing, where the font (Debian: fonts-dejavu-core) is not installed.
bool drawLabel(Image& image, int x, int y, const std::string& text, int pixel_size, const std::array<float, 3>& colour);

}  // namespace tinviz
