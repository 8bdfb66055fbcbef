#include "host/io/readers/tiff_stack.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <memory>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"
#include "host/io/readers/parallel_planes.h"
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

// Receives the decoded samples of the plane at `slot` (z·C + c). Called from several threads
// at once, for different slots.
using PlaneSink = std::function<void(std::size_t slot, const std::vector<unsigned char>& raw)>;

// The slots in the order their pages lie in the file, each thread reading forwards; a page
// given to two planes is corrupt metadata.
std::vector<std::size_t> slotsInFileOrder(const TiffFile& file, const std::vector<std::uint64_t>& pages) {
    std::vector<std::size_t> order(pages.size());
    for (std::size_t slot = 0; slot < pages.size(); ++slot) order[slot] = slot;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return pages[a] < pages[b]; });
    for (std::size_t i = 1; i < order.size(); ++i)
        if (pages[order[i]] == pages[order[i - 1]])
            throw Error(fmt::format("{}: bad metadata: page {} is given to two planes", file.path(), pages[order[i]] + 1));
    return order;
}

// The wanted pages through their IFDs, each thread with its own handle on the file going
// straight to its pages by the IFD offsets the scan recorded.
void readPlanesThroughIfds(const TiffFile& file, const PageScan& scan, const std::vector<std::uint64_t>& pages,
                           const PlaneSink& sink, const LoadProgress& progress) {
    const std::vector<std::size_t> order = slotsInFileOrder(file, pages);
    decodePlanes(
        order,
        [&]() -> PlaneDecoder {
            auto own = std::make_shared<TiffFile>(file.path());
            auto raw = std::make_shared<std::vector<unsigned char>>();
            return [&, own, raw](std::size_t slot) {
                const PageFormat& page = scan.pages[pages[slot]];
                own->goToPage(page, pages[slot] + 1);
                decodePage(*own, page, pages[slot] + 1, *raw);
                sink(slot, *raw);
            };
        },
        file.path(), progress);
}

// Planes stored back to back from `offset`, uncompressed, in the file's byte order.
void readContiguousPlanes(const TiffFile& file, const PageFormat& first, std::uint64_t offset,
                          const std::vector<std::uint64_t>& pages, const PlaneSink& sink,
                          const LoadProgress& progress) {
    spdlog::debug("{}: reading the ImageJ pages as one contiguous block", file.path());
    const std::size_t bytes_per_sample = first.bits / 8u;
    const std::size_t page_bytes = std::size_t(first.width) * first.height * bytes_per_sample;
    const bool swap = TIFFIsByteSwapped(file.get()) != 0;
    const std::vector<std::size_t> order = slotsInFileOrder(file, pages);
    decodePlanes(
        order,
        [&]() -> PlaneDecoder {
            auto stream = std::make_shared<std::ifstream>(file.path(), std::ios::binary);
            auto raw = std::make_shared<std::vector<unsigned char>>(page_bytes);
            return [&, stream, raw](std::size_t slot) {
                stream->seekg(std::streamoff(offset + pages[slot] * page_bytes));
                if (!stream->read(reinterpret_cast<char*>(raw->data()), std::streamsize(page_bytes)))
                    file.corrupt(fmt::format("cannot read page {}", pages[slot] + 1));
                if (swap && bytes_per_sample > 1)
                    for (std::size_t i = 0; i < page_bytes; i += bytes_per_sample)
                        std::reverse(raw->begin() + std::ptrdiff_t(i),
                                     raw->begin() + std::ptrdiff_t(i + bytes_per_sample));
                sink(slot, *raw);
            };
        },
        file.path(), progress);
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
    const std::size_t passes = isMapped(samples) ? 2 : 1;
    const auto readPlanes = [&](std::size_t pass, const PlaneSink& sink) {
        const LoadProgress progress = passProgress(builder.progress(), pass, passes);
        if (contiguous)
            readContiguousPlanes(file, first, *contiguous, pages, sink, progress);
        else
            readPlanesThroughIfds(file, scan, pages, sink, progress);
    };
    const std::size_t plane_samples = std::size_t(first.width) * first.height;
    // Mapped samples (int16, float32) need each channel's whole range before the first is
    // stored: a first pass finds each plane's, decoding page by page rather than holding the
    // file's values, so the memory is the same as for 16-bit data.
    std::vector<ValueRange> ranges(shape.channels);
    if (isMapped(samples)) {
        std::vector<ValueRange> plane_ranges(pages.size());
        readPlanes(0, [&](std::size_t slot, const std::vector<unsigned char>& raw) {
            widenRange(plane_ranges[slot], raw.data(), plane_samples, first.width, samples, path,
                       fmt::format(" on page {}", pages[slot] + 1));
        });
        for (std::size_t slot = 0; slot < pages.size(); ++slot) {
            ValueRange& range = ranges[slot % shape.channels];
            range.min = std::min(range.min, plane_ranges[slot].min);
            range.max = std::max(range.max, plane_ranges[slot].max);
        }
        for (std::size_t c = 0; c < shape.channels; ++c)
            builder.setSource(channel0 + c, sourceRangeOf(samples, ranges[c]));
    }
    readPlanes(passes - 1, [&](std::size_t slot, const std::vector<unsigned char>& raw) {
        const std::size_t channel = slot % shape.channels;
        storeSamples(raw.data(), plane_samples, samples, ranges[channel],
                     builder.section(channel0 + channel, slot / shape.channels));
    });
    builder.record(path, layout->format(), shape.channels, shape.spacing);
}

}  // namespace tinviz::readers
