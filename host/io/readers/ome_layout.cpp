// OME-TIFF: an OME-XML ImageDescription giving SizeC/SizeZ/SizeT, DimensionOrder, the physical
// pixel sizes with their units, and optionally TiffData elements saying which IFD holds which
// plane. Only single-file OME-TIFFs are read.
#include <fmt/format.h>
#include <pugixml.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <limits>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"
#include "host/io/readers/tiff_layout.h"

namespace tinviz::readers {
namespace {

namespace fs = std::filesystem;

std::string_view localName(const char* name) {
    const std::string_view full(name);
    const auto colon = full.find(':');
    return colon == std::string_view::npos ? full : full.substr(colon + 1);
}

pugi::xml_node childByLocalName(pugi::xml_node parent, std::string_view name) {
    for (pugi::xml_node child : parent.children())
        if (child.type() == pugi::node_element && localName(child.name()) == name) return child;
    return {};
}

// Whether the first element of an XML description (past declaration and comments) is OME.
bool looksLikeOme(std::string_view description) {
    for (auto open = description.find('<'); open != std::string_view::npos; open = description.find('<', open + 1)) {
        if (open + 1 < description.size() && (description[open + 1] == '?' || description[open + 1] == '!')) continue;
        const auto end = description.find_first_of(" \t\r\n/>", open + 1);
        const std::string name(description.substr(open + 1, end - open - 1));
        return localName(name.c_str()) == "OME";
    }
    return false;
}

struct OmeBlock {  // one TiffData element: `count` planes from `first_plane` in IFDs from `ifd`
    std::uint64_t first_plane = 0, count = 0, ifd = 0;
};

struct OmePixels {
    std::uint64_t size_x = 0, size_y = 0, size_z = 0, size_c = 0, time_points = 0;
    std::string order;  // the letters after XY, lower case, fastest first: "zct", "czt", ...
    std::vector<OmeBlock> blocks;
    FileSpacing spacing;

    std::uint64_t planeIndex(std::uint64_t c, std::uint64_t z, std::uint64_t t) const {
        std::uint64_t index = 0, stride = 1;
        for (char axis : order) {
            const auto [coordinate, size] = axis == 'c'   ? std::pair{c, size_c}
                                            : axis == 'z' ? std::pair{z, size_z}
                                                          : std::pair{t, time_points};
            index += coordinate * stride;
            stride *= size;
        }
        return index;
    }
};

OmePixels parseOme(const std::string& path, const std::string& xml) {
    pugi::xml_document document;
    const pugi::xml_parse_result parsed = document.load_buffer(xml.data(), xml.size());
    if (!parsed)
        throw Error(fmt::format("{}: malformed OME-XML: {} at offset {}", path, parsed.description(), parsed.offset));
    const pugi::xml_node ome = document.document_element();
    const pugi::xml_node image = childByLocalName(ome, "Image");
    const pugi::xml_node pixels = childByLocalName(image, "Pixels");
    if (!pixels)
        throw Error(fmt::format(
            "{}: unsupported OME-TIFF: the OME-XML has no Image/Pixels (a file of a multi-file "
            "set with its metadata elsewhere?)",
            path));
    std::size_t image_count = 0;
    for (pugi::xml_node child : ome.children())
        if (child.type() == pugi::node_element && localName(child.name()) == "Image") ++image_count;
    if (image_count > 1) spdlog::warn("{}: the OME-TIFF holds {} images (series); loading the first", path, image_count);

    OmePixels result;
    const auto size = [&](const char* name) {
        const auto value = parseCount(pixels.attribute(name).value());
        if (!value)
            throw Error(fmt::format("{}: bad OME-XML: Pixels {}=\"{}\"", path, name, pixels.attribute(name).value()));
        if (*value == 0) throw Error(fmt::format("{}: zero-sized: the OME-XML says {}=0", path, name));
        if (*value > kMaxAxis)
            throw Error(fmt::format("{}: absurd dimensions: the OME-XML says {}={}", path, name, *value));
        return *value;
    };
    result.size_x = size("SizeX");
    result.size_y = size("SizeY");
    result.size_z = size("SizeZ");
    result.size_c = size("SizeC");
    result.time_points = size("SizeT");

    const std::string order = pixels.attribute("DimensionOrder").value();
    std::string letters = order.size() == 5 && order.compare(0, 2, "XY") == 0 ? order.substr(2) : "";
    std::string sorted = letters;
    std::sort(sorted.begin(), sorted.end());
    if (sorted != "CTZ") throw Error(fmt::format("{}: bad OME-XML: DimensionOrder=\"{}\"", path, order));
    result.order = toLower(letters);

    const std::string type = pixels.attribute("Type").value();
    // The pages' own tags decide how samples are read; the Type only refuses early what no page
    // could hold in a form tinviz reads ("float" is OME's name for float32).
    if (!type.empty() && type != "uint8" && type != "uint16" && type != "int16" && type != "float")
        throw Error(fmt::format("{}: unsupported sample type {} (OME Pixels Type); tinviz reads "
                                "8- and 16-bit unsigned integer, 16-bit signed integer and 32-bit "
                                "floating-point samples",
                                path, type));

    // OME's default length unit is the micrometre.
    const std::array<const char*, 3> axes{"X", "Y", "Z"};
    for (std::size_t axis = 0; axis < 3; ++axis) {
        const std::string name = std::string("PhysicalSize") + axes[axis];
        const auto value = parseDouble(pixels.attribute(name.c_str()).value());
        if (!value) continue;
        const pugi::xml_attribute unit_attribute = pixels.attribute((name + "Unit").c_str());
        const auto microns = unit_attribute ? micronsPerUnit(unit_attribute.value()) : 1.0;
        if (!microns) {
            spdlog::warn("{}: ignoring {} in unit \"{}\"", path, name, unit_attribute.value());
            continue;
        }
        if (usable(*value * *microns)) result.spacing.um[axis] = *value * *microns;
    }

    const std::string own_name = fs::path(path).filename().string();
    for (pugi::xml_node data : pixels.children()) {
        if (data.type() != pugi::node_element || localName(data.name()) != "TiffData") continue;
        const pugi::xml_node uuid = childByLocalName(data, "UUID");
        if (uuid && uuid.attribute("FileName") &&
            fs::path(uuid.attribute("FileName").value()).filename().string() != own_name)
            throw Error(fmt::format(
                "{}: unsupported OME-TIFF: planes are stored in another file ({}); tinviz reads "
                "single-file OME-TIFFs",
                path, uuid.attribute("FileName").value()));
        const auto number = [&](const char* name) { return parseCount(data.attribute(name).value()).value_or(0); };
        OmeBlock block;
        block.ifd = number("IFD");
        // Every number from the file is checked before it is used in index arithmetic.
        const std::uint64_t first_c = number("FirstC"), first_z = number("FirstZ"), first_t = number("FirstT");
        if (first_c >= result.size_c || first_z >= result.size_z || first_t >= result.time_points)
            throw Error(fmt::format("{}: bad OME-XML: TiffData FirstC/FirstZ/FirstT = {}/{}/{} lies outside "
                                    "SizeC/SizeZ/SizeT = {}/{}/{}",
                                    path, first_c, first_z, first_t, result.size_c, result.size_z,
                                    result.time_points));
        block.first_plane = result.planeIndex(first_c, first_z, first_t);
        // PlaneCount defaults to 1 where an IFD is named; else OME says "every IFD of the
        // file", taken here as every plane so that a short file shows up as truncated.
        if (data.attribute("PlaneCount"))
            block.count = number("PlaneCount");
        else
            block.count = data.attribute("IFD") ? 1 : result.size_c * result.size_z * result.time_points;
        result.blocks.push_back(block);
    }
    return result;
}

// Pages (IFDs) of the planes of time point 0, indexed z·C + c.
std::vector<std::uint64_t> omePlanePages(const TiffFile& file, const OmePixels& pixels, std::size_t page_count) {
    const std::uint64_t channels = pixels.size_c, sections = pixels.size_z;
    if (pixels.blocks.empty()) {
        const std::uint64_t promised = channels * sections * pixels.time_points;
        if (page_count < promised)
            file.corrupt(fmt::format("the OME-XML promises {} pages but the file holds {}", promised, page_count));
        std::vector<std::uint64_t> pages;
        for (std::uint64_t z = 0; z < sections; ++z)
            for (std::uint64_t c = 0; c < channels; ++c) pages.push_back(pixels.planeIndex(c, z, 0));
        return pages;
    }
    // Planes sorted by index, so that each TiffData block finds its planes by bisection.
    std::vector<std::pair<std::uint64_t, std::size_t>> wanted;
    for (std::uint64_t z = 0; z < sections; ++z)
        for (std::uint64_t c = 0; c < channels; ++c)
            wanted.emplace_back(pixels.planeIndex(c, z, 0), std::size_t(z * channels + c));
    std::sort(wanted.begin(), wanted.end());
    constexpr auto kUnset = std::numeric_limits<std::uint64_t>::max();
    std::vector<std::uint64_t> pages(wanted.size(), kUnset);
    for (const OmeBlock& block : pixels.blocks) {
        // Compared without adding: IFD + PlaneCount from a file can wrap past 2^64.
        if (block.ifd > page_count || block.count > page_count - block.ifd)
            file.corrupt(fmt::format("the OME-XML promises pages from IFD {} for {} planes but the file holds {}",
                                     block.ifd, block.count, page_count));
        auto it = std::lower_bound(wanted.begin(), wanted.end(), std::pair{block.first_plane, std::size_t(0)});
        for (; it != wanted.end() && it->first - block.first_plane < block.count; ++it)
            pages[it->second] = block.ifd + (it->first - block.first_plane);
    }
    for (std::size_t slot = 0; slot < pages.size(); ++slot)
        if (pages[slot] == kUnset)
            throw Error(fmt::format("{}: bad OME-XML: no TiffData holds channel {}, section {}", file.path(),
                                    slot % channels, slot / channels));
    return pages;
}

class OmeLayout : public TiffLayout {
public:
    explicit OmeLayout(std::string description) : description_(std::move(description)) {}

    const char* format() const override { return "ome-tiff"; }

    // The XML is parsed only once the pages are known to be whole: a cut file says so first.
    StackShape shape(const TiffFile& file, const PageScan& scan, const PageFormat& first) override {
        if (!scan.broken.empty()) file.corrupt(scan.broken);
        pixels_ = parseOme(file.path(), description_);
        if (pixels_.size_x != first.width || pixels_.size_y != first.height)
            throw Error(fmt::format("{}: the OME-XML says {}x{} but page 1 is {}x{}", file.path(), pixels_.size_x,
                                    pixels_.size_y, first.width, first.height));
        return {pixels_.size_c, pixels_.size_z, pixels_.time_points, pixels_.spacing};
    }

    std::vector<std::uint64_t> planePages(const TiffFile& file, const PageScan& scan) override {
        return omePlanePages(file, pixels_, scan.pages.size());
    }

private:
    std::string description_;
    OmePixels pixels_;
};

}  // namespace

std::unique_ptr<TiffLayout> recogniseOme(const TiffFile&, const std::string& description) {
    if (!looksLikeOme(description)) return nullptr;
    return std::make_unique<OmeLayout>(description);
}

}  // namespace tinviz::readers
