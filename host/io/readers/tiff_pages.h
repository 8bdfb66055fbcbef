#pragma once
// TIFF access for every reader of TIFF files, through libtiff: opening with tinviz's own error
// messages, the format of each page (IFD) and the checks on it, the scan of a file's pages
// before anything is allocated, calibration from the resolution tags, and page decoding.
#include <tiffio.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "host/io/readers/sample_mapping.h"
#include "host/io/readers/stack_builder.h"
#include "host/io/tiff_messages.h"
#include "host/io/volume.h"

namespace tinviz::readers {

struct PageFormat;

// An open TIFF whose libtiff errors end up in tinviz's messages instead of on stderr.
class TiffFile {
public:
    explicit TiffFile(const std::string& path);  // throws "not a readable TIFF file"
    ~TiffFile() { TIFFClose(tif_); }
    TiffFile(const TiffFile&) = delete;
    TiffFile& operator=(const TiffFile&) = delete;

    TIFF* get() const { return tif_; }
    const std::string& path() const { return messages_->path; }
    // " (libtiff: …)" with libtiff's last error, or nothing.
    std::string detail() const;
    [[noreturn]] void corrupt(std::string_view what) const;  // "truncated or corrupt TIFF: …"
    // Makes `page` (scanned by scanPages, 1-based `page_number` for messages) the current one.
    void goToPage(const PageFormat& page, std::size_t page_number) const;

private:
    std::unique_ptr<tiff::Messages> messages_;  // libtiff holds its address
    TIFF* tif_ = nullptr;
};

// What one TIFF page (IFD) holds, as far as choosing and checking pages needs.
struct PageFormat {
    std::uint32_t width = 0, height = 0;
    std::uint16_t bits = 1, samples = 1, sample_format = SAMPLEFORMAT_UINT;
    std::uint16_t photometric = PHOTOMETRIC_MINISBLACK;
    bool reduced = false;  // a thumbnail or pyramid level rather than a section
    // Where the page's IFD starts in the file: what lets another handle on the file go
    // straight to this page (TiffFile::goToPage) when pages are decoded in parallel.
    std::uint64_t ifd_offset = 0;
    // Why the page's image data cannot be what its header declares (empty: it can be), found
    // from the strip or tile table alone, so that a bad file is refused before any voxel
    // is allocated (pageDataProblem).
    std::string data_problem;
};

// The format of the current page; `file_size` bounds where its strips or tiles may lie.
PageFormat readPageFormat(TIFF* tif, std::uint64_t file_size);

// The page's sample type, or nothing for samples tinviz does not read.
std::optional<FileSamples> fileSamplesOf(const PageFormat& page);

// "16-bit unsigned integer", "32-bit floating point", … for messages.
std::string describeSamples(std::uint16_t bits, std::uint16_t sample_format);

// Throws, naming `path` and the page (1-based, as Fiji counts slices), for a page tinviz cannot
// read: zero-sized, several samples per pixel, an unsupported sample type or photometric.
void checkPageFormat(const std::string& path, const PageFormat& page, std::size_t page_number);

struct PageScan {
    std::vector<PageFormat> pages;
    std::string broken;  // why the chain of IFDs ended early, if it did
};

// Reads every IFD (not the pixels) so that page counts can be checked before allocating.
// Leaves the file at its last page.
PageScan scanPages(const TiffFile& file);

// The first page that is not a thumbnail (or the last page): where a plain stack starts.
std::size_t firstFullPage(const PageScan& scan);

// The size of the file on disk; corrupt() when it cannot be told.
std::uint64_t fileSize(const TiffFile& file);

// Microns per ResolutionUnit (TIFF's default unit is the inch); nothing for "no unit".
std::optional<double> micronsPerResolutionUnit(TIFF* tif);

// Pixel size along x and y from the current page's X/YResolution in the given unit.
void setXYFromResolution(TIFF* tif, std::optional<double> microns_per_unit, FileSpacing& spacing);

// The current page's ImageDescription, or "".
std::string imageDescription(TIFF* tif);

// The current page's size, before its format is checked.
std::uint32_t pageWidth(TIFF* tif);
std::uint32_t pageHeight(TIFF* tif);

// Decodes the current page into `raw`: width × height samples of bits/8 bytes each, in host
// byte order, row-major. libtiff undoes compression, predictors and byte order.
void decodePage(const TiffFile& file, const PageFormat& page, std::size_t page_number,
                std::vector<unsigned char>& raw);

}  // namespace tinviz::readers
