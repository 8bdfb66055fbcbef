// ImageJ hyperstacks: "ImageJ=1.54f\nimages=12\nchannels=2\nslices=3\nframes=2\n…" in the first
// page's ImageDescription, the calibration unit there too and 1/pixel size in XResolution.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"
#include "host/io/readers/tiff_layout.h"

namespace tinviz::readers {
namespace {

using KeyValues = std::map<std::string, std::string, std::less<>>;

KeyValues parseKeyValues(std::string_view text) {
    KeyValues values;
    while (!text.empty()) {
        const auto end = std::min(text.find('\n'), text.size());
        const std::string_view line = text.substr(0, end);
        text.remove_prefix(std::min(end + 1, text.size()));
        const auto equals = line.find('=');
        if (equals != std::string_view::npos) values.emplace(trim(line.substr(0, equals)), trim(line.substr(equals + 1)));
    }
    return values;
}

// ImageJ names page orders like "xyczt(default)" or "xyzct": the letters after x and y run
// from fastest to slowest.
std::optional<std::string> parseImageJOrder(std::string_view text) {
    std::string order;
    for (char ch : toLower(text.substr(0, text.find('(')))) {
        if (ch == 'c' || ch == 'z' || ch == 't') order += ch;
        else if (ch != 'x' && ch != 'y' && ch != ' ') return std::nullopt;
    }
    std::string sorted = order;
    std::sort(sorted.begin(), sorted.end());
    if (sorted != "ctz") return std::nullopt;
    return order;
}

// ImageJ writes the pixels of all pages back to back and reads them that way. Files past
// 4 GiB (and tifffile's large ImageJ files) carry only the first IFD, so the rest of the
// pages can be found only like this. Returns the offset of page 0's pixels when the file
// is laid out so and long enough for `pages` pages.
std::optional<std::uint64_t> contiguousPixelOffset(const TiffFile& file, const PageFormat& first, std::uint64_t pages) {
    TIFF* tif = file.get();
    if (!TIFFSetDirectory(tif, 0) || TIFFIsTiled(tif)) return std::nullopt;
    std::uint16_t compression = COMPRESSION_NONE;
    TIFFGetFieldDefaulted(tif, TIFFTAG_COMPRESSION, &compression);
    if (compression != COMPRESSION_NONE) return std::nullopt;
    const std::uint64_t page_bytes = std::uint64_t(first.width) * first.height * (first.bits / 8u);
    const std::uint64_t offset = TIFFGetStrileOffset(tif, 0);
    std::uint64_t next = offset;
    for (std::uint32_t strip = 0; strip < TIFFNumberOfStrips(tif); ++strip) {
        if (TIFFGetStrileOffset(tif, strip) != next) return std::nullopt;
        next += TIFFGetStrileByteCount(tif, strip);
    }
    std::error_code error;
    const std::uint64_t file_size = std::filesystem::file_size(file.path(), error);
    if (error || next != offset + page_bytes || file_size < offset + pages * page_bytes) return std::nullopt;
    return offset;
}

class ImageJLayout : public TiffLayout {
public:
    ImageJLayout(const TiffFile& file, const std::string& description) {
        const std::string& path = file.path();
        const KeyValues values = parseKeyValues(description);
        const auto count = [&](std::string_view key) -> std::optional<std::uint64_t> {
            const auto it = values.find(key);
            if (it == values.end()) return std::nullopt;
            const auto value = parseCount(it->second);
            if (!value) throw Error(fmt::format("{}: bad ImageJ metadata {}={}", path, key, it->second));
            if (*value == 0) throw Error(fmt::format("{}: zero-sized: the ImageJ metadata says {}=0", path, key));
            return value;
        };
        const auto images = count("images");
        images_ = images.value_or(1);
        shape_.channels = count("channels").value_or(1);
        const auto slices = count("slices");
        const auto frames = count("frames");
        shape_.frames = frames.value_or(1);
        // Old ImageJ stacks give only images=: then every page of a channel is a section.
        shape_.sections = slices ? *slices : frames ? 1 : std::max<std::uint64_t>(1, images_ / shape_.channels);
        if (const auto it = values.find("order"); it != values.end()) {
            const auto order = parseImageJOrder(it->second);
            if (!order) throw Error(fmt::format("{}: bad ImageJ metadata order={}", path, it->second));
            order_ = *order;
        }
        const std::uint64_t planes = shape_.channels * shape_.sections * shape_.frames;
        if (shape_.channels > kMaxAxis || shape_.sections > kMaxAxis || shape_.frames > kMaxAxis || planes != images_)
            throw Error(fmt::format(
                "{}: inconsistent ImageJ metadata: channels={} x slices={} x frames={} does not "
                "match images={}",
                path, shape_.channels, shape_.sections, shape_.frames, images_));

        // ImageJ keeps the calibration unit in the description and 1/pixel size in XResolution.
        TIFF* tif = file.get();
        std::optional<double> microns_per_unit;
        if (const auto it = values.find("unit"); it != values.end())
            microns_per_unit = micronsPerUnit(it->second);
        else
            microns_per_unit = micronsPerResolutionUnit(tif);
        setXYFromResolution(tif, microns_per_unit, shape_.spacing);
        if (const auto it = values.find("spacing"); it != values.end() && microns_per_unit) {
            const auto spacing = parseDouble(it->second);
            if (spacing && usable(std::abs(*spacing) * *microns_per_unit))
                shape_.spacing.um[2] = std::abs(*spacing) * *microns_per_unit;
        }
    }

    const char* format() const override { return "imagej-hyperstack"; }

    StackShape shape(const TiffFile& file, const PageScan& scan, const PageFormat& first) override {
        const std::size_t page_count = scan.pages.size();
        if (page_count < images_ || !scan.broken.empty()) {
            contiguous_offset_ = contiguousPixelOffset(file, first, images_);
            if (!contiguous_offset_)
                file.corrupt(scan.broken.empty() ? fmt::format("the ImageJ metadata promises {} pages but "
                                                               "the file holds {}",
                                                               images_, page_count)
                                                 : scan.broken);
        }
        return shape_;
    }

    std::vector<std::uint64_t> planePages(const TiffFile&, const PageScan&) override {
        return pagesInOrder(order_, shape_.channels, shape_.sections, shape_.frames);
    }

    std::optional<std::uint64_t> contiguousOffset() const override { return contiguous_offset_; }

private:
    std::uint64_t images_ = 1;
    std::string order_ = "czt";
    StackShape shape_;
    std::optional<std::uint64_t> contiguous_offset_;
};

}  // namespace

std::unique_ptr<TiffLayout> recogniseImageJ(const TiffFile& file, const std::string& description) {
    if (description.rfind("ImageJ=", 0) != 0) return nullptr;
    return std::make_unique<ImageJLayout>(file, description);
}

}  // namespace tinviz::readers
