// A plain multi-page TIFF (no ImageJ, OME or tifffile metadata): one channel, one section per
// page, thumbnails and pyramid levels (reduced images) skipped; x and y spacing from the
// resolution tags.
#include "host/io/readers/tiff_layout.h"

namespace tinviz::readers {
namespace {

class PlainTiffLayout : public TiffLayout {
public:
    explicit PlainTiffLayout(const TiffFile& file) {
        setXYFromResolution(file.get(), micronsPerResolutionUnit(file.get()), spacing_);
    }

    const char* format() const override { return "tiff"; }
    std::size_t referencePage(const PageScan& scan) const override { return firstFullPage(scan); }

    StackShape shape(const TiffFile& file, const PageScan& scan, const PageFormat&) override {
        if (!scan.broken.empty()) file.corrupt(scan.broken);
        for (std::size_t page = firstFullPage(scan); page < scan.pages.size(); ++page)
            if (!scan.pages[page].reduced) pages_.push_back(page);
        return {1, pages_.size(), 1, spacing_};
    }

    std::vector<std::uint64_t> planePages(const TiffFile&, const PageScan&) override { return pages_; }

private:
    FileSpacing spacing_;
    std::vector<std::uint64_t> pages_;
};

}  // namespace

std::unique_ptr<TiffLayout> plainTiffLayout(const TiffFile& file) { return std::make_unique<PlainTiffLayout>(file); }

}  // namespace tinviz::readers
