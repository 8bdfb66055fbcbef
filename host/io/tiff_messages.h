#pragma once
// libtiff's messages, kept for tinviz's own one-line errors instead of printed to stderr.
// Shared by the stack loader and the TIFF writer (internal to tinviz::io).
#include <memory>
#include <string>

#include <tiffio.h>

namespace tinviz::tiff {

struct Messages {
    std::string path;        // the file, named in every message
    std::string last_error;  // libtiff's last error, one line
};

using OpenOptions = std::unique_ptr<TIFFOpenOptions, decltype(&TIFFOpenOptionsFree)>;

// Options for TIFFOpenExt whose handlers keep errors in `messages` (which must outlive the
// TIFF handle: libtiff holds its address) and send warnings — ImageJ's private tags
// 50838/50839 and the like, harmless — to the debug log only.
OpenOptions openOptions(Messages* messages);

}  // namespace tinviz::tiff
