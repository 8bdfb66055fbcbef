#include "host/io/readers/section_series.h"

#include <glob.h>

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <functional>
#include <memory>
#include <string_view>

#include "host/error.h"
#include "host/io/png_io.h"
#include "host/io/readers/metadata_text.h"
#include "host/io/readers/parallel_planes.h"
#include "host/io/readers/tiff_pages.h"

namespace tinviz::readers {
namespace {

namespace fs = std::filesystem;

// "sec2" before "sec10": runs of digits compare by their value.
bool naturalLess(std::string_view a, std::string_view b) {
    const auto digit = [](char ch) { return ch >= '0' && ch <= '9'; };
    std::size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        if (digit(a[i]) && digit(b[j])) {
            const std::size_t i_end = std::find_if_not(a.begin() + i, a.end(), digit) - a.begin();
            const std::size_t j_end = std::find_if_not(b.begin() + j, b.end(), digit) - b.begin();
            std::string_view x = a.substr(i, i_end - i), y = b.substr(j, j_end - j);
            x.remove_prefix(std::min(x.find_first_not_of('0'), x.size()));
            y.remove_prefix(std::min(y.find_first_not_of('0'), y.size()));
            if (x.size() != y.size()) return x.size() < y.size();
            if (x != y) return x < y;
            i = i_end;
            j = j_end;
        } else {
            if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
            ++i;
            ++j;
        }
    }
    if ((i == a.size()) != (j == b.size())) return i == a.size();
    return a < b;  // equal numerically ("1" and "01"): any fixed order
}

enum class SectionKind { Tiff, Png, Other };

SectionKind sectionKind(const fs::path& file) {
    const std::string extension = toLower(file.extension().string());
    if (extension == ".tif" || extension == ".tiff") return SectionKind::Tiff;
    if (extension == ".png") return SectionKind::Png;
    return SectionKind::Other;
}

std::vector<std::string> listSections(const std::string& input, bool is_folder) {
    std::vector<std::string> files;
    if (is_folder) {
        std::error_code error;
        for (const auto& entry : fs::directory_iterator(input, error)) {
            const std::string name = entry.path().filename().string();
            std::error_code ignored;  // an entry that vanished or cannot be read is skipped
            if (!name.empty() && name[0] != '.' && entry.is_regular_file(ignored) &&
                sectionKind(entry.path()) != SectionKind::Other)
                files.push_back(entry.path().string());
        }
        if (error) throw Error(fmt::format("{}: cannot list the folder: {}", input, error.message()));
        if (files.empty()) throw Error(fmt::format("{}: the folder holds no TIFF or PNG images", input));
    } else {
        glob_t matches{};
        const int status = glob(input.c_str(), 0, nullptr, &matches);
        for (std::size_t i = 0; status == 0 && i < matches.gl_pathc; ++i) {
            std::error_code ignored;
            if (fs::is_regular_file(matches.gl_pathv[i], ignored)) files.emplace_back(matches.gl_pathv[i]);
        }
        globfree(&matches);
        if (files.empty()) throw Error(fmt::format("{}: no such file, and no images match the pattern", input));
    }
    std::sort(files.begin(), files.end(), naturalLess);
    return files;
}

// The channel's name: the folder's, or the pattern's stem without its wildcards.
std::string seriesName(const std::string& input, bool is_folder) {
    fs::path path(input);
    if (path.filename().empty()) path = path.parent_path();
    if (is_folder) return path.filename().string();
    std::string stem = path.stem().string();
    stem.erase(std::remove_if(stem.begin(), stem.end(),
                              [](char ch) { return ch == '*' || ch == '?' || ch == '[' || ch == ']'; }),
               stem.end());
    while (!stem.empty() && std::string_view("_-. ").find(stem.back()) != std::string_view::npos) stem.pop_back();
    if (stem.empty()) stem = path.parent_path().filename().string();
    return stem.empty() ? "sections" : stem;
}

struct SectionFormat {
    std::uint32_t width = 0, height = 0;
    FileSamples samples = FileSamples::UInt8;
    FileSpacing spacing;  // x and y at most
};

// Sees a section's format before its samples are decoded, to refuse a section that does not
// match the others before anything is allocated for it.
using SectionCheck = std::function<void(const SectionFormat&)>;

// Reads one section's format and, unless `raw` is null, its samples: width × height of the
// file's sample type, decoded, in host byte order.
SectionFormat readTiffSection(const std::string& file, const SectionCheck& check, std::vector<unsigned char>* raw) {
    TiffFile tiff(file);
    std::error_code error;
    const PageFormat page = readPageFormat(tiff.get(), fs::file_size(file, error));
    checkPageFormat(file, page, 1);
    if (!page.data_problem.empty()) tiff.corrupt(page.data_problem);
    if (!TIFFLastDirectory(tiff.get()))
        throw Error(fmt::format("{}: unsupported: a section image with several pages; a series "
                                "takes one section per file",
                                file));
    SectionFormat format{page.width, page.height, *fileSamplesOf(page), {}};
    setXYFromResolution(tiff.get(), micronsPerResolutionUnit(tiff.get()), format.spacing);
    check(format);
    if (raw) decodePage(tiff, page, 1, *raw);
    return format;
}

// Through libpng, not OpenImageIO: a section series loads without the OpenImageIO module.
SectionFormat readPngSection(const std::string& file, const SectionCheck& check, std::vector<unsigned char>* raw) {
    // A palette PNG gives its indices, as a palette TIFF does (issue 10 §7).
    const PngPixels png = readPng(file, PngPalette::Indices);  // throws "not a readable image" / "truncated or corrupt image"
    if (png.channels != 1)
        throw Error(fmt::format("{}: unsupported: {} channels per pixel; tinviz reads greyscale "
                                "section images",
                                file, png.channels));
    if (png.width <= 0 || png.height <= 0)
        throw Error(fmt::format("{}: zero-sized image ({}x{})", file, png.width, png.height));
    const SectionFormat format{std::uint32_t(png.width), std::uint32_t(png.height),
                               png.bit_depth == 8 ? FileSamples::UInt8 : FileSamples::UInt16, {}};
    check(format);
    if (raw) {
        raw->resize(png.samples.size() * bytesPerSample(format.samples));
        if (format.samples == FileSamples::UInt8)
            std::copy(png.samples.begin(), png.samples.end(), raw->begin());  // 8-bit values, one byte each
        else
            std::memcpy(raw->data(), png.samples.data(), raw->size());
    }
    return format;
}

SectionFormat readSection(const std::string& file, const SectionCheck& check, std::vector<unsigned char>* raw) {
    switch (sectionKind(file)) {
        case SectionKind::Tiff: return readTiffSection(file, check, raw);
        case SectionKind::Png: return readPngSection(file, check, raw);
        case SectionKind::Other: break;
    }
    throw Error(fmt::format("{}: unsupported section image; tinviz reads TIFF and PNG sections", file));
}

}  // namespace

bool hasGlobCharacters(const std::string& input) { return input.find_first_of("*?[") != std::string::npos; }

void readSectionSeries(const std::string& input, bool is_folder, StackBuilder& builder) {
    const std::vector<std::string> files = listSections(input, is_folder);
    const SectionFormat expected = readSection(files.front(), [](const SectionFormat&) {}, nullptr);
    builder.admit(input, expected.width, expected.height, files.size(), 1, expected.samples);
    const std::size_t channel = builder.addChannels(seriesName(input, is_folder), 1);
    const auto matching = [&](const std::string& file) {
        return [&, file](const SectionFormat& format) {
            if (format.width != expected.width || format.height != expected.height)
                throw Error(fmt::format("{}: section sizes differ: {}x{} here but {}x{} in {}", file, format.width,
                                        format.height, expected.width, expected.height, files.front()));
            if (format.samples != expected.samples)
                throw Error(fmt::format("{}: section sample types differ: {} here but {} in {}", file,
                                        fileSamplesName(format.samples), fileSamplesName(expected.samples),
                                        files.front()));
        };
    };
    const std::size_t plane_samples = std::size_t(expected.width) * expected.height;
    std::vector<std::size_t> order(files.size());
    for (std::size_t z = 0; z < files.size(); ++z) order[z] = z;
    const std::size_t passes = isMapped(expected.samples) ? 2 : 1;
    // Each section is its own file: the threads of decodePlanes read different files.
    const auto readSections = [&](std::size_t pass, const std::function<void(std::size_t z, const std::vector<unsigned char>&)>& sink) {
        decodePlanes(
            order,
            [&]() -> PlaneDecoder {
                auto raw = std::make_shared<std::vector<unsigned char>>();
                return [&, raw](std::size_t z) {
                    readSection(files[z], matching(files[z]), raw.get());
                    sink(z, *raw);
                };
            },
            input, passProgress(builder.progress(), pass, passes));
    };
    // Mapped samples (int16, float32) take the range of the whole series: a first pass over
    // the files finds each section's (tiff_stack.cpp does the same over pages).
    ValueRange range;
    if (isMapped(expected.samples)) {
        std::vector<ValueRange> section_ranges(files.size());
        readSections(0, [&](std::size_t z, const std::vector<unsigned char>& raw) {
            widenRange(section_ranges[z], raw.data(), plane_samples, expected.width, expected.samples, files[z], "");
        });
        for (const ValueRange& section : section_ranges) {
            range.min = std::min(range.min, section.min);
            range.max = std::max(range.max, section.max);
        }
        builder.setSource(channel, sourceRangeOf(expected.samples, range));
    }
    readSections(passes - 1, [&](std::size_t z, const std::vector<unsigned char>& raw) {
        storeSamples(raw.data(), plane_samples, expected.samples, range, builder.section(channel, z));
    });
    builder.record(input, "section-series", 1, expected.spacing);
}

}  // namespace tinviz::readers
