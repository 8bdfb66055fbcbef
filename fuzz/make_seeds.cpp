// Writes the seed TIFFs of fuzz/corpus/stack_loader: one small file per layout the loader
// reads, so that the fuzzer starts from inputs that reach every reader rather than having to
// discover the TIFF header. Usage: make_fuzz_seeds OUTPUT_FOLDER. The seeds are committed;
// rerun scripts/make-fuzz-seeds.sh only when a new layout is added.
#include <tiffio.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "host/io/tiff_writer.h"
#include "host/io/volume.h"

namespace {

using tinviz::SampleType;
using tinviz::Volume;

// A few voxels only: seeds must stay small (libFuzzer mutates every byte), and every voxel
// differs so that a reader that swaps axes still decodes something distinct.
Volume smallVolume(int channels, SampleType type) {
    Volume v;
    v.size = {5, 4, 3};
    v.spacing_um = {0.2, 0.25, 1.0};
    v.sample_type = type;
    for (int c = 0; c < channels; ++c) {
        tinviz::Channel channel;
        channel.name = "c" + std::to_string(c);
        channel.voxels.resize(v.voxelCount());
        for (std::size_t i = 0; i < channel.voxels.size(); ++i)
            channel.voxels[i] = std::uint16_t(type == SampleType::UInt8 ? (i * 7 + c * 50) % 256 : i * 300 + c * 1000);
        v.channels.push_back(std::move(channel));
    }
    return v;
}

// A plain multi-page 16-bit TIFF written with libtiff, strips or tiles, in either byte order.
bool writePlain(const std::string& path, const char* mode, std::uint16_t compression, bool tiled,
                std::uint16_t predictor) {
    TIFF* tif = TIFFOpen(path.c_str(), mode);
    if (!tif) return false;
    const std::uint32_t width = 19, height = 17;
    for (int page = 0; page < 2; ++page) {
        TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, width);
        TIFFSetField(tif, TIFFTAG_IMAGELENGTH, height);
        TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 16);
        TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
        TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
        TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
        TIFFSetField(tif, TIFFTAG_COMPRESSION, compression);
        if (predictor != 1) TIFFSetField(tif, TIFFTAG_PREDICTOR, predictor);
        TIFFSetField(tif, TIFFTAG_XRESOLUTION, 5.0f);
        TIFFSetField(tif, TIFFTAG_YRESOLUTION, 5.0f);
        TIFFSetField(tif, TIFFTAG_RESOLUTIONUNIT, RESUNIT_CENTIMETER);
        std::vector<std::uint16_t> samples(std::size_t(width) * height);
        for (std::size_t i = 0; i < samples.size(); ++i) samples[i] = std::uint16_t(page * 5000 + i * 13);
        if (tiled) {
            const std::uint32_t edge = 16;  // partial tiles at the right and bottom edges
            TIFFSetField(tif, TIFFTAG_TILEWIDTH, edge);
            TIFFSetField(tif, TIFFTAG_TILELENGTH, edge);
            std::vector<std::uint16_t> tile(edge * edge);
            for (std::uint32_t y0 = 0; y0 < height; y0 += edge)
                for (std::uint32_t x0 = 0; x0 < width; x0 += edge) {
                    for (std::uint32_t y = 0; y < edge; ++y)
                        for (std::uint32_t x = 0; x < edge; ++x)
                            tile[y * edge + x] = (y0 + y < height && x0 + x < width)
                                                     ? samples[(y0 + y) * width + x0 + x] : 0;
                    if (TIFFWriteEncodedTile(tif, TIFFComputeTile(tif, x0, y0, 0, 0), tile.data(),
                                             tmsize_t(tile.size() * 2)) < 0)
                        return false;
                }
        } else {
            const std::uint32_t rows = 6;  // three strips, the last one short
            TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, rows);
            for (std::uint32_t y0 = 0, strip = 0; y0 < height; y0 += rows, ++strip) {
                const std::uint32_t strip_rows = std::min(rows, height - y0);
                if (TIFFWriteEncodedStrip(tif, strip, samples.data() + y0 * width,
                                          tmsize_t(strip_rows * width * 2)) < 0)
                    return false;
            }
        }
        if (!TIFFWriteDirectory(tif)) return false;
    }
    TIFFClose(tif);
    return true;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: make_fuzz_seeds OUTPUT_FOLDER\n");
        return 2;
    }
    const std::filesystem::path out = argv[1];
    std::filesystem::create_directories(out);
    tinviz::writeImageJHyperstack(smallVolume(2, SampleType::UInt16), (out / "imagej-hyperstack-16bit.tif").string());
    tinviz::writeImageJHyperstack(smallVolume(3, SampleType::UInt8), (out / "imagej-hyperstack-8bit.tif").string());
    tinviz::writeOmeTiff(smallVolume(2, SampleType::UInt16), (out / "ome-xyzct.ome.tif").string(), "XYZCT");
    tinviz::writeOmeTiff(smallVolume(2, SampleType::UInt8), (out / "ome-xyczt-8bit.ome.tif").string(), "XYCZT");
    const bool ok = writePlain((out / "plain-strips.tif").string(), "w", COMPRESSION_NONE, false, 1) &&
                    writePlain((out / "big-endian-lzw-predictor.tif").string(), "wb", COMPRESSION_LZW, false, 2) &&
                    writePlain((out / "tiled-deflate.tif").string(), "w", COMPRESSION_ADOBE_DEFLATE, true, 1) &&
                    writePlain((out / "packbits-strips.tif").string(), "w", COMPRESSION_PACKBITS, false, 1);
    if (!ok) {
        std::fprintf(stderr, "make_fuzz_seeds: libtiff could not write a seed\n");
        return 1;
    }
    return 0;
}
