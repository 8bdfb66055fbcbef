#include "host/io/readers/tiff_stack.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"
#include "host/io/readers/tiff_layout.h"

namespace tinviz::readers {
namespace {

namespace fs = std::filesystem;

// The layouts in the order they are tried: the first that claims a file reads it. ImageJ's
// and OME's descriptions say what they are; tifffile's JSON only when it has a "shape"; any
// other TIFF is a plain stack.
std::unique_ptr<TiffLayout> recogniseLayout(const TiffFile& file, const std::string& description) {
    if (auto layout = recogniseImageJ(file, description)) return layout;
    if (auto layout = recogniseOme(file, description)) return layout;
    if (auto layout = recogniseTifffileShape(file, description)) return layout;
    return plainTiffLayout(file);
}

std::string stemOf(const std::string& path) {
    fs::path stem = fs::path(path).stem();
    if (toLower(stem.extension().string()) == ".ome") stem = stem.stem();  // x.ome.tif
    return stem.string();
}

// A single section over several time points is a time-lapse image, not a volume; Fiji users
// sometimes have z and t swapped, so say how to fix that.
void checkNotTimeSeriesOnly(const std::string& path, std::uint64_t sections, std::uint64_t frames) {
    if (sections == 1 && frames > 1)
        throw Error(fmt::format(
            "{}: a time series of {} frames with 1 z section is too thin: tinviz needs at least "
            "2 sections along z (if the frames are z sections, swap them in Fiji: Image > "
            "Hyperstacks > Re-order Hyperstack)",
            path, frames));
}

// Every page that will be read matches the reference page and has its strips or tiles in the
// file, so that nothing is allocated for a file that cannot be read whole.
void checkPlanePages(const TiffFile& file, const PageScan& scan, const std::vector<std::uint64_t>& pages,
                     std::size_t reference) {
    const std::string& path = file.path();
    const PageFormat& first = scan.pages[reference];
    for (std::uint64_t page : pages) {
        const PageFormat& other = scan.pages[page];
        checkPageFormat(path, other, page + 1);
        if (other.width != first.width || other.height != first.height)
            throw Error(fmt::format("{}: page sizes differ: page {} is {}x{} but page {} "
                                    "is {}x{}; the pages of one stack must have one size",
                                    path, page + 1, other.width, other.height, reference + 1, first.width,
                                    first.height));
        if (other.bits != first.bits)
            throw Error(fmt::format("{}: page sample types differ: page {} is {}-bit but "
                                    "page {} is {}-bit",
                                    path, page + 1, other.bits, reference + 1, first.bits));
        if (other.sample_format != first.sample_format)
            throw Error(fmt::format("{}: page sample types differ: page {} is {} but page {} is {}", path, page + 1,
                                    describeSamples(other.bits, other.sample_format), reference + 1,
                                    describeSamples(first.bits, first.sample_format)));
    }
}

void checkPlaneData(const TiffFile& file, const PageScan& scan, const std::vector<std::uint64_t>& pages) {
    for (std::uint64_t page : pages)
        if (!scan.pages[page].data_problem.empty())
            file.corrupt(fmt::format("page {}: {}", page + 1, scan.pages[page].data_problem));
}

// Receives the decoded samples of the plane at `slot` (z·C + c).
using PlaneSink = std::function<void(std::size_t slot, const std::vector<unsigned char>& raw)>;

// One pass through the IFDs in file order, decoding the pages that are wanted.
void readPlanesThroughIfds(const TiffFile& file, const PageScan& scan, const std::vector<std::uint64_t>& pages,
                           const PlaneSink& sink) {
    constexpr std::size_t kUnused = std::numeric_limits<std::size_t>::max();
    const std::uint64_t last = *std::max_element(pages.begin(), pages.end());
    std::vector<std::size_t> slot_of_page(last + 1, kUnused);
    for (std::size_t slot = 0; slot < pages.size(); ++slot) {
        if (slot_of_page[pages[slot]] != kUnused)
            throw Error(fmt::format("{}: bad metadata: page {} is given to two planes", file.path(), pages[slot] + 1));
        slot_of_page[pages[slot]] = slot;
    }
    TIFF* tif = file.get();
    if (!TIFFSetDirectory(tif, 0)) file.corrupt("cannot return to page 1");
    std::vector<unsigned char> raw;
    for (std::uint64_t page = 0;; ++page) {
        if (const std::size_t slot = slot_of_page[page]; slot != kUnused) {
            decodePage(file, scan.pages[page], page + 1, raw);
            sink(slot, raw);
        }
        if (page == last) break;
        if (!TIFFReadDirectory(tif)) file.corrupt(fmt::format("cannot read the directory of page {}", page + 2));
    }
}

// Planes stored back to back from `offset`, uncompressed, in the file's byte order.
void readContiguousPlanes(const TiffFile& file, const PageFormat& first, std::uint64_t offset,
                          const std::vector<std::uint64_t>& pages, const PlaneSink& sink) {
    spdlog::debug("{}: reading the ImageJ pages as one contiguous block", file.path());
    const std::size_t bytes_per_sample = first.bits / 8u;
    const std::size_t page_bytes = std::size_t(first.width) * first.height * bytes_per_sample;
    const bool swap = TIFFIsByteSwapped(file.get()) != 0;
    std::ifstream stream(file.path(), std::ios::binary);
    std::vector<unsigned char> raw(page_bytes);
    for (std::size_t slot = 0; slot < pages.size(); ++slot) {
        stream.seekg(std::streamoff(offset + pages[slot] * page_bytes));
        if (!stream.read(reinterpret_cast<char*>(raw.data()), std::streamsize(page_bytes)))
            file.corrupt(fmt::format("cannot read page {}", pages[slot] + 1));
        if (swap && bytes_per_sample > 1)
            for (std::size_t i = 0; i < page_bytes; i += bytes_per_sample)
                std::reverse(raw.begin() + std::ptrdiff_t(i), raw.begin() + std::ptrdiff_t(i + bytes_per_sample));
        sink(slot, raw);
    }
}

}  // namespace

std::vector<std::uint64_t> pagesInOrder(std::string_view order, std::uint64_t channels, std::uint64_t sections,
                                        std::uint64_t frames) {
    std::map<char, std::uint64_t> stride;
    std::uint64_t running = 1;
    for (char axis : order) {
        stride[axis] = running;
        running *= axis == 'c' ? channels : axis == 'z' ? sections : frames;
    }
    std::vector<std::uint64_t> pages;
    pages.reserve(channels * sections);
    for (std::uint64_t z = 0; z < sections; ++z)
        for (std::uint64_t c = 0; c < channels; ++c) pages.push_back(c * stride['c'] + z * stride['z']);
    return pages;
}

void readTiffStack(const std::string& path, StackBuilder& builder) {
    const TiffFile file(path);
    const std::unique_ptr<TiffLayout> layout = recogniseLayout(file, imageDescription(file.get()));
    const PageScan scan = scanPages(file);
    const std::size_t reference = layout->referencePage(scan);
    const PageFormat& first = scan.pages[reference];
    checkPageFormat(path, first, reference + 1);
    const FileSamples samples = *fileSamplesOf(first);

    const StackShape shape = layout->shape(file, scan, first);
    checkNotTimeSeriesOnly(path, shape.sections, shape.frames);
    builder.admit(path, first.width, first.height, shape.sections, shape.channels, samples);
    const std::vector<std::uint64_t> pages = layout->planePages(file, scan);
    if (shape.frames > 1) spdlog::info("{}: a time series of {} time points; loading the first", path, shape.frames);

    const std::optional<std::uint64_t> contiguous = layout->contiguousOffset();
    if (!contiguous) checkPlanePages(file, scan, pages, reference);
    if (first.photometric == PHOTOMETRIC_MINISWHITE)
        spdlog::warn("{}: stored as white-is-zero; reading the stored values unchanged", path);
    if (!contiguous) checkPlaneData(file, scan, pages);

    const std::size_t channel0 = builder.addChannels(stemOf(path), shape.channels);
    const auto readPlanes = [&](const PlaneSink& sink) {
        if (contiguous)
            readContiguousPlanes(file, first, *contiguous, pages, sink);
        else
            readPlanesThroughIfds(file, scan, pages, sink);
    };
    const std::size_t plane_samples = std::size_t(first.width) * first.height;
    // Mapped samples (int16, float32) need each channel's whole range before the first is
    // stored: a first pass finds it, decoding page by page rather than holding the file's
    // values, so the memory is the same as for 16-bit data.
    std::vector<ValueRange> ranges(shape.channels);
    if (isMapped(samples)) {
        readPlanes([&](std::size_t slot, const std::vector<unsigned char>& raw) {
            widenRange(ranges[slot % shape.channels], raw.data(), plane_samples, first.width, samples,
                       path, fmt::format(" on page {}", pages[slot] + 1));
        });
        for (std::size_t c = 0; c < shape.channels; ++c)
            builder.setSource(channel0 + c, sourceRangeOf(samples, ranges[c]));
    }
    readPlanes([&](std::size_t slot, const std::vector<unsigned char>& raw) {
        const std::size_t channel = slot % shape.channels;
        storeSamples(raw.data(), plane_samples, samples, ranges[channel],
                     builder.section(channel0 + channel, slot / shape.channels));
    });
    builder.record(path, layout->format(), shape.channels, shape.spacing);
}

}  // namespace tinviz::readers
