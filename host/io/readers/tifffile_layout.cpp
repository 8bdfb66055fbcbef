// tifffile's "shaped" files: `tifffile.imwrite(path, array)` (what napari and scikit-image
// users save) stores the array's shape as JSON in the first page's ImageDescription, e.g.
// {"shape": [2, 12, 48, 64]} or, with metadata={'axes': ...}, {"axes": "CZYX", "shape": [...]}.
// The pages are the array's leading dimensions flattened in C order (the last varies fastest).
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <cctype>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"
#include "host/io/readers/tiff_layout.h"

namespace tinviz::readers {
namespace {

struct TifffileShape {
    std::uint64_t channels = 1, sections = 1, frames = 1;
    std::string order;    // for pagesInOrder: the leading axes, fastest first ("zc" for CZYX)
    std::string reading;  // how the axes were read, for the log: "C=2, Z=12 (axes CZYX)"
};

std::optional<TifffileShape> parseTifffileShape(const std::string& path, const std::string& description,
                                                std::uint32_t width, std::uint32_t height) {
    if (description.empty() || description.front() != '{') return std::nullopt;
    const nlohmann::json doc = nlohmann::json::parse(description, nullptr, /*allow_exceptions=*/false);
    if (!doc.is_object() || !doc.contains("shape")) return std::nullopt;
    const nlohmann::json& shape_json = doc["shape"];
    std::vector<std::uint64_t> shape;
    if (shape_json.is_array())
        for (const auto& n : shape_json)
            if (n.is_number_unsigned() && n.get<std::uint64_t>() <= kMaxAxis) shape.push_back(n.get<std::uint64_t>());
    if (shape.size() != shape_json.size() || shape.size() < 2 || shape.size() > 6)
        throw Error(fmt::format("{}: tifffile shape {}: expected 2 to 6 whole numbers up to {}", path,
                                shape_json.dump(), kMaxAxis));
    const std::size_t leading = shape.size() - 2;
    if (shape[leading] != height || shape[leading + 1] != width)
        throw Error(fmt::format("{}: tifffile shape {} ends in {}x{} (Y, X) but page 1 is {}x{}", path,
                                shape_json.dump(), shape[leading], shape[leading + 1], height, width));
    // The axes: stored, or by convention (ZYX, CZYX, TCZYX: the channel-first order napari
    // and scikit-image use).
    std::string axes;
    bool stored = false;
    if (doc.contains("axes") && doc["axes"].is_string()) {
        axes = doc["axes"].get<std::string>();
        stored = true;
        if (axes.size() != shape.size())
            throw Error(fmt::format("{}: tifffile axes \"{}\" do not match its shape {}", path, axes, shape_json.dump()));
        if (toLower(axes.substr(leading)) != "yx")
            throw Error(fmt::format("{}: tifffile axes \"{}\": tinviz reads stacks whose last two axes are Y and X",
                                    path, axes));
    } else {
        static const char* const conventions[] = {"", "Z", "CZ", "TCZ"};
        if (leading > 3)
            throw Error(fmt::format("{}: tifffile shape {} has {} axes before Y and X and no \"axes\" to say what "
                                    "they are; save with metadata={{'axes': ...}}",
                                    path, shape_json.dump(), leading));
        axes = std::string(conventions[leading]) + "YX";
    }
    TifffileShape result;
    std::vector<std::string> parts;
    for (std::size_t i = leading; i-- > 0;) {
        const char axis = char(std::toupper(static_cast<unsigned char>(axes[i])));
        std::uint64_t* count = axis == 'C'   ? &result.channels
                               : axis == 'Z' ? &result.sections
                               : axis == 'T' ? &result.frames
                                             : nullptr;
        if (!count) {
            if (shape[i] == 1) continue;  // a length-1 axis of any kind holds nothing to place
            throw Error(fmt::format("{}: tifffile axes \"{}\": axis {} (length {}) is none of T, C, Z", path, axes,
                                    axes[i], shape[i]));
        }
        if (result.order.find(char(std::tolower(axis))) != std::string::npos)
            throw Error(fmt::format("{}: tifffile axes \"{}\" name {} twice", path, axes, axis));
        *count = shape[i];
        result.order.push_back(char(std::tolower(axis)));
    }
    for (std::size_t i = 0; i < leading; ++i) parts.push_back(fmt::format("{}={}", axes[i], shape[i]));
    result.reading = fmt::format("{} (axes {}{})", fmt::join(parts, ", "), axes,
                                 stored ? "" : ", not stored: the channel-first convention assumed");
    return result;
}

class TifffileLayout : public TiffLayout {
public:
    TifffileLayout(const TiffFile& file, TifffileShape shape) : shape_(std::move(shape)) {
        setXYFromResolution(file.get(), micronsPerResolutionUnit(file.get()), spacing_);
    }

    const char* format() const override { return "tifffile-shaped"; }
    // Leading thumbnails are skipped as in a plain stack: tifffile writes none, but the shape
    // describes the array, not the file's other pages.
    std::size_t referencePage(const PageScan& scan) const override { return firstFullPage(scan); }

    StackShape shape(const TiffFile& file, const PageScan& scan, const PageFormat&) override {
        if (!scan.broken.empty()) file.corrupt(scan.broken);
        const std::uint64_t planes = shape_.channels * shape_.sections * shape_.frames;
        if (planes != scan.pages.size())
            throw Error(fmt::format("{}: the tifffile shape promises {} pages ({}) but the file holds {}", file.path(),
                                    planes, shape_.reading, scan.pages.size()));
        spdlog::info("{}: a tifffile array, read as {}", file.path(), shape_.reading);
        return {shape_.channels, shape_.sections, shape_.frames, spacing_};
    }

    std::vector<std::uint64_t> planePages(const TiffFile&, const PageScan&) override {
        return pagesInOrder(shape_.order, shape_.channels, shape_.sections, shape_.frames);
    }

private:
    TifffileShape shape_;
    FileSpacing spacing_;
};

}  // namespace

std::unique_ptr<TiffLayout> recogniseTifffileShape(const TiffFile& file, const std::string& description) {
    auto shape = parseTifffileShape(file.path(), description, pageWidth(file.get()), pageHeight(file.get()));
    if (!shape) return nullptr;
    return std::make_unique<TifffileLayout>(file, std::move(*shape));
}

}  // namespace tinviz::readers
