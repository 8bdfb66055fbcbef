#pragma once
// How a TIFF file lays a stack out in its pages. Each flavour of TIFF that tinviz knows — an
// ImageJ hyperstack, an OME-TIFF, tifffile's shaped arrays, a plain multi-page stack — is one
// TiffLayout, in a file of its own; tiff_stack.cpp asks each in turn whether a file is its
// kind (a new flavour is one more file and one more line in that list) and then does what all
// share: the page checks, the memory cap, and the reading.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "host/io/readers/stack_builder.h"
#include "host/io/readers/tiff_pages.h"

namespace tinviz::readers {

struct StackShape {
    std::uint64_t channels = 1, sections = 0, frames = 1;  // only the first frame is loaded
    FileSpacing spacing;
};

class TiffLayout {
public:
    virtual ~TiffLayout() = default;

    // The name `tinviz info` gives the input ("imagej-hyperstack", "ome-tiff", …).
    virtual const char* format() const = 0;

    // The page the others must match: page 0, unless the layout skips thumbnails ahead of the
    // sections.
    virtual std::size_t referencePage(const PageScan&) const { return 0; }

    // Channels, sections and frames the file declares, checked against its pages; `first` is
    // the reference page, whose format has been checked. Called before anything is allocated.
    virtual StackShape shape(const TiffFile& file, const PageScan& scan, const PageFormat& first) = 0;

    // Which page holds each plane of the first frame, at z·C + c. Called once the volume has
    // been admitted.
    virtual std::vector<std::uint64_t> planePages(const TiffFile& file, const PageScan& scan) = 0;

    // Where the planes lie back to back behind one IFD (ImageJ's large files), the offset of
    // the first plane's samples; pages are then read from there rather than through their IFDs.
    virtual std::optional<std::uint64_t> contiguousOffset() const { return std::nullopt; }
};

// Each recogniser looks at the first page (description and tags: the file is still on page
// 1, so that calibration can be read from it) and returns its layout, or null when the file
// is not its kind. It throws when the file is its kind but its metadata is bad.
std::unique_ptr<TiffLayout> recogniseImageJ(const TiffFile& file, const std::string& description);
std::unique_ptr<TiffLayout> recogniseOme(const TiffFile& file, const std::string& description);
std::unique_ptr<TiffLayout> recogniseTifffileShape(const TiffFile& file, const std::string& description);
std::unique_ptr<TiffLayout> plainTiffLayout(const TiffFile& file);  // takes any TIFF

// Pages of the planes of frame 0, indexed z·C + c, for a page order given as the letters
// c, z, t from fastest to slowest varying (ImageJ's order=, tifffile's axes).
std::vector<std::uint64_t> pagesInOrder(std::string_view order, std::uint64_t channels, std::uint64_t sections,
                                        std::uint64_t frames);

}  // namespace tinviz::readers
