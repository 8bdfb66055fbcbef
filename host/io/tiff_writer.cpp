#include "host/io/tiff_writer.h"

#include <tiffio.h>
#include <unistd.h>

#include <fmt/format.h>
#include <pugixml.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <vector>

#include "host/error.h"
#include "host/io/tiff_messages.h"

namespace tinviz {
namespace {

namespace fs = std::filesystem;

// Classic TIFF addresses 4 GiB; larger volumes go to BigTIFF, which Fiji opens through
// Bio-Formats but ImageJ's own reader does not.
constexpr std::uint64_t kClassicTiffLimit = (std::uint64_t(1) << 32) - (std::uint64_t(1) << 24);

void checkVolume(const Volume& volume, const std::string& path) {
    if (volume.channels.empty() || volume.size[0] < 1 || volume.size[1] < 1 || volume.size[2] < 1)
        throw Error(fmt::format("{}: cannot write an empty volume ({}x{}x{}, {} channels)", path,
                                volume.size[0], volume.size[1], volume.size[2],
                                volume.channels.size()));
    for (double spacing : volume.spacing_um)
        if (!std::isfinite(spacing) || spacing <= 0)
            throw Error(fmt::format("{}: cannot write: voxel spacing {}x{}x{} µm is not positive",
                                    path, volume.spacing_um[0], volume.spacing_um[1],
                                    volume.spacing_um[2]));
    for (std::size_t c = 0; c < volume.channels.size(); ++c)
        if (volume.channels[c].voxels.size() != volume.voxelCount())
            throw Error(fmt::format("{}: cannot write: channel {} holds {} voxels, not {}", path, c,
                                    volume.channels[c].voxels.size(), volume.voxelCount()));
}

// Writes the sections of a volume as pages of a TIFF at `path`, by way of a temporary file in
// the same folder, so that a failed write never leaves a partial file under the final name.
class TiffPageWriter {
public:
    TiffPageWriter(const Volume& volume, std::string path) : volume_(volume), path_(std::move(path)) {
        const fs::path target(path_);
        temporary_ = (target.parent_path() /
                      fmt::format(".{}.{}.tmp", target.filename().string(), getpid()))
                         .string();
        const std::uint64_t bytes = std::uint64_t(volume.voxelCount()) * volume.channels.size() *
                                    (volume.sample_type == SampleType::UInt8 ? 1 : 2);
        const bool big = bytes > kClassicTiffLimit;
        if (big)
            spdlog::warn("{}: {:.1f} GiB is past classic TIFF's 4 GiB; writing BigTIFF", path_,
                         double(bytes) / double(1u << 30));
        messages_.path = path_;
        tif_ = TIFFOpenExt(temporary_.c_str(), big ? "w8" : "w", tiff::openOptions(&messages_).get());
        if (!tif_) fail("cannot create the file");
    }
    ~TiffPageWriter() {
        if (tif_) TIFFClose(tif_);
        if (!committed_) {
            std::error_code ignored;
            fs::remove(temporary_, ignored);
        }
    }
    TiffPageWriter(const TiffPageWriter&) = delete;
    TiffPageWriter& operator=(const TiffPageWriter&) = delete;

    void writePage(int channel, int z, const std::string& description) {
        const int nx = volume_.size[0], ny = volume_.size[1];
        const bool bytes = volume_.sample_type == SampleType::UInt8;
        TIFFSetField(tif_, TIFFTAG_SUBFILETYPE, 0u);
        TIFFSetField(tif_, TIFFTAG_IMAGEWIDTH, std::uint32_t(nx));
        TIFFSetField(tif_, TIFFTAG_IMAGELENGTH, std::uint32_t(ny));
        TIFFSetField(tif_, TIFFTAG_BITSPERSAMPLE, bytes ? 8 : 16);
        TIFFSetField(tif_, TIFFTAG_SAMPLESPERPIXEL, 1);
        TIFFSetField(tif_, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
        TIFFSetField(tif_, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
        TIFFSetField(tif_, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
        TIFFSetField(tif_, TIFFTAG_COMPRESSION, COMPRESSION_NONE);
        // One strip per page, as ImageJ writes, so ImageJ can read the pages back to back.
        TIFFSetField(tif_, TIFFTAG_ROWSPERSTRIP, std::uint32_t(ny));
        TIFFSetField(tif_, TIFFTAG_XRESOLUTION, float(1.0 / volume_.spacing_um[0]));
        TIFFSetField(tif_, TIFFTAG_YRESOLUTION, float(1.0 / volume_.spacing_um[1]));
        TIFFSetField(tif_, TIFFTAG_RESOLUTIONUNIT, RESUNIT_NONE);
        TIFFSetField(tif_, TIFFTAG_SOFTWARE, "tinviz");
        if (!description.empty()) TIFFSetField(tif_, TIFFTAG_IMAGEDESCRIPTION, description.c_str());

        const std::size_t count = std::size_t(nx) * std::size_t(ny);
        const std::uint16_t* samples =
            volume_.channels[std::size_t(channel)].voxels.data() + std::size_t(z) * count;
        tmsize_t written = 0;
        if (bytes) {
            buffer8_.resize(count);
            for (std::size_t i = 0; i < count; ++i) {
                if (samples[i] > 255)
                    fail(fmt::format("channel {} holds the value {}, too large for uint8", channel,
                                     samples[i]));
                buffer8_[i] = static_cast<unsigned char>(samples[i]);
            }
            written = TIFFWriteEncodedStrip(tif_, 0, buffer8_.data(), tmsize_t(count));
        } else {
            buffer16_.assign(samples, samples + count);  // libtiff may swab its input in place
            written = TIFFWriteEncodedStrip(tif_, 0, buffer16_.data(), tmsize_t(count * 2));
        }
        if (written < 0) fail(fmt::format("cannot write channel {}, section {}", channel, z));
        if (!TIFFWriteDirectory(tif_)) fail("cannot write a TIFF directory");
    }

    void commit() {
        const bool flushed = TIFFFlush(tif_) != 0;
        TIFFClose(tif_);
        tif_ = nullptr;
        if (!flushed) fail("cannot finish the file");
        std::error_code error;
        fs::rename(temporary_, path_, error);
        if (error) fail("cannot rename " + temporary_ + " into place: " + error.message());
        committed_ = true;
    }

private:
    [[noreturn]] void fail(const std::string& what) const {
        throw Error(fmt::format("{}: {}{}", path_, what,
                                messages_.last_error.empty() ? "" : " (libtiff: " + messages_.last_error + ")"));
    }

    const Volume& volume_;
    std::string path_, temporary_;
    tiff::Messages messages_;  // libtiff holds its address
    TIFF* tif_ = nullptr;
    bool committed_ = false;
    std::vector<unsigned char> buffer8_;
    std::vector<std::uint16_t> buffer16_;
};

std::string imagejDescription(const Volume& volume) {
    const std::size_t channels = volume.channels.size();
    const int z = volume.size[2];
    std::string text = fmt::format("ImageJ=1.54f\nimages={}\n", std::size_t(z) * channels);
    if (channels > 1)
        text += fmt::format("channels={}\nslices={}\nhyperstack=true\nmode=composite\n", channels, z);
    else
        text += fmt::format("slices={}\n", z);
    text += fmt::format("unit=micron\nspacing={}\nloop=false\n", volume.spacing_um[2]);
    return text;
}

std::string omeXml(const Volume& volume, const std::string& path, const std::string& order) {
    pugi::xml_document document;
    pugi::xml_node declaration = document.append_child(pugi::node_declaration);
    declaration.append_attribute("version") = "1.0";
    declaration.append_attribute("encoding") = "UTF-8";
    pugi::xml_node ome = document.append_child("OME");
    ome.append_attribute("xmlns") = "http://www.openmicroscopy.org/Schemas/OME/2016-06";
    ome.append_attribute("xmlns:xsi") = "http://www.w3.org/2001/XMLSchema-instance";
    ome.append_attribute("xsi:schemaLocation") =
        "http://www.openmicroscopy.org/Schemas/OME/2016-06 "
        "http://www.openmicroscopy.org/Schemas/OME/2016-06/ome.xsd";
    ome.append_attribute("Creator") = "tinviz";
    pugi::xml_node image = ome.append_child("Image");
    image.append_attribute("ID") = "Image:0";
    image.append_attribute("Name") = fs::path(path).filename().string().c_str();
    pugi::xml_node pixels = image.append_child("Pixels");
    const std::string micrometre = "\xC2\xB5m";
    const auto attribute = [&](const char* name, const std::string& value) {
        pixels.append_attribute(name) = value.c_str();
    };
    attribute("ID", "Pixels:0");
    attribute("DimensionOrder", order);
    attribute("Type", sampleTypeName(volume.sample_type));
    attribute("SizeX", std::to_string(volume.size[0]));
    attribute("SizeY", std::to_string(volume.size[1]));
    attribute("SizeZ", std::to_string(volume.size[2]));
    attribute("SizeC", std::to_string(volume.channels.size()));
    attribute("SizeT", "1");
    attribute("PhysicalSizeX", fmt::format("{}", volume.spacing_um[0]));
    attribute("PhysicalSizeXUnit", micrometre);
    attribute("PhysicalSizeY", fmt::format("{}", volume.spacing_um[1]));
    attribute("PhysicalSizeYUnit", micrometre);
    attribute("PhysicalSizeZ", fmt::format("{}", volume.spacing_um[2]));
    attribute("PhysicalSizeZUnit", micrometre);
    for (std::size_t c = 0; c < volume.channels.size(); ++c) {
        pugi::xml_node channel = pixels.append_child("Channel");
        channel.append_attribute("ID") = fmt::format("Channel:0:{}", c).c_str();
        channel.append_attribute("Name") = volume.channels[c].name.c_str();
        channel.append_attribute("SamplesPerPixel") = 1;
    }
    pugi::xml_node data = pixels.append_child("TiffData");
    data.append_attribute("IFD") = 0;
    data.append_attribute("PlaneCount") =
        static_cast<unsigned long long>(volume.channels.size() * std::size_t(volume.size[2]));
    std::ostringstream text;
    document.save(text, "  ", pugi::format_default | pugi::format_no_declaration, pugi::encoding_utf8);
    return "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n" + text.str();
}

}  // namespace

void writeImageJHyperstack(const Volume& volume, const std::string& path) {
    checkVolume(volume, path);
    const std::string description = imagejDescription(volume);
    TiffPageWriter writer(volume, path);
    const int channels = int(volume.channels.size());
    for (int z = 0; z < volume.size[2]; ++z)
        for (int c = 0; c < channels; ++c)
            writer.writePage(c, z, z == 0 && c == 0 ? description : std::string());
    writer.commit();
}

void writeOmeTiff(const Volume& volume, const std::string& path,
                  const std::string& dimension_order) {
    checkVolume(volume, path);
    std::string sorted = dimension_order.size() == 5 && dimension_order.compare(0, 2, "XY") == 0
                             ? dimension_order.substr(2)
                             : std::string();
    std::sort(sorted.begin(), sorted.end());
    if (sorted != "CTZ")
        throw Error(fmt::format("{}: cannot write: bad OME DimensionOrder \"{}\"", path,
                                dimension_order));
    const std::string description = omeXml(volume, path, dimension_order);
    TiffPageWriter writer(volume, path);
    // With one time point the order reduces to whether C or Z varies faster.
    const bool channel_fastest = dimension_order.find('C') < dimension_order.find('Z');
    const int channels = int(volume.channels.size()), sections = volume.size[2];
    const int pages = channels * sections;
    for (int page = 0; page < pages; ++page) {
        const int c = channel_fastest ? page % channels : page / sections;
        const int z = channel_fastest ? page / channels : page % sections;
        writer.writePage(c, z, page == 0 ? description : std::string());
    }
    writer.commit();
}

void writeRgb16Tiff(const std::string& path, int width, int height, const std::uint16_t* rgb) {
    tiff::Messages messages{path, {}};  // libtiff holds its address until TIFFClose
    const auto fail = [&](const std::string& what) {
        throw Error(fmt::format("{}: {}{}", path, what,
                                messages.last_error.empty() ? "" : " (libtiff: " + messages.last_error + ")"));
    };
    TIFF* tif = TIFFOpenExt(path.c_str(), "w", tiff::openOptions(&messages).get());
    if (!tif) fail("cannot create the file");
    const std::unique_ptr<TIFF, decltype(&TIFFClose)> closer(tif, TIFFClose);
    TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, std::uint32_t(width));
    TIFFSetField(tif, TIFFTAG_IMAGELENGTH, std::uint32_t(height));
    TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 16);
    TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 3);
    TIFFSetField(tif, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
    TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_RGB);
    TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    // Deflate with the horizontal predictor, as OpenImageIO wrote these files before.
    TIFFSetField(tif, TIFFTAG_COMPRESSION, COMPRESSION_ADOBE_DEFLATE);
    TIFFSetField(tif, TIFFTAG_PREDICTOR, PREDICTOR_HORIZONTAL);
    TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, TIFFDefaultStripSize(tif, 0));
    TIFFSetField(tif, TIFFTAG_SOFTWARE, "tinviz");
    // One row at a time through a copy: libtiff may swab or predict its input in place.
    std::vector<std::uint16_t> row(std::size_t(width) * 3);
    for (int y = 0; y < height; ++y) {
        std::copy_n(rgb + std::size_t(y) * row.size(), row.size(), row.begin());
        if (TIFFWriteScanline(tif, row.data(), std::uint32_t(y), 0) < 0) fail(fmt::format("cannot write row {}", y));
    }
    if (!TIFFWriteDirectory(tif)) fail("cannot write the TIFF directory");
}

}  // namespace tinviz
