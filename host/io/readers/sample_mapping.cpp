#include "host/io/readers/sample_mapping.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "host/error.h"

namespace tinviz::readers {
namespace {

// The value of decoded sample i, for the mapped types.
double valueAt(const unsigned char* raw, std::size_t i, FileSamples samples) {
    if (samples == FileSamples::Float32) {
        float value = 0;
        std::memcpy(&value, raw + i * sizeof(float), sizeof(float));
        return double(value);
    }
    std::int16_t value = 0;
    std::memcpy(&value, raw + i * sizeof(std::int16_t), sizeof(std::int16_t));
    return double(value);
}

}  // namespace

const char* fileSamplesName(FileSamples samples) {
    switch (samples) {
        case FileSamples::UInt8: return "uint8";
        case FileSamples::UInt16: return "uint16";
        case FileSamples::Int16: return "int16";
        case FileSamples::Float32: return "float32";
    }
    return "?";
}

std::string describeKept(FileSamples samples) {
    if (!isMapped(samples)) return fileSamplesName(samples);
    return fmt::format("{} (mapped to uint16)", fileSamplesName(samples));
}

SampleType storedType(FileSamples samples) {
    return samples == FileSamples::UInt8 ? SampleType::UInt8 : SampleType::UInt16;
}

std::size_t bytesPerSample(FileSamples samples) {
    switch (samples) {
        case FileSamples::UInt8: return 1;
        case FileSamples::UInt16:
        case FileSamples::Int16: return 2;
        case FileSamples::Float32: return 4;
    }
    return 1;
}

bool isMapped(FileSamples samples) { return samples == FileSamples::Int16 || samples == FileSamples::Float32; }

void widenRange(ValueRange& range, const unsigned char* raw, std::size_t count, std::size_t width,
                FileSamples samples, const std::string& path, const std::string& page) {
    for (std::size_t i = 0; i < count; ++i) {
        const double value = valueAt(raw, i, samples);
        if (!std::isfinite(value))
            throw Error(fmt::format("{}: {} sample{} at x={}, y={}; tinviz maps {} samples linearly from their "
                                    "range onto 16 bits, where NaN and infinity have no place (replace them with "
                                    "numbers first, e.g. Fiji: Process > Math > Remove NaNs)",
                                    path, std::isnan(value) ? "a NaN" : "an infinite", page, i % width, i / width,
                                    fileSamplesName(samples)));
        range.min = std::min(range.min, value);
        range.max = std::max(range.max, value);
    }
}

void storeSamples(const unsigned char* raw, std::size_t count, FileSamples samples, const ValueRange& range,
                  std::uint16_t* destination) {
    switch (samples) {
        case FileSamples::UInt8: std::copy(raw, raw + count, destination); return;
        case FileSamples::UInt16: std::memcpy(destination, raw, count * sizeof(std::uint16_t)); return;
        case FileSamples::Int16:
        case FileSamples::Float32: break;
    }
    const double span = range.max - range.min;
    if (!(span > 0)) {  // one value throughout: it is the bottom of its range
        std::fill(destination, destination + count, std::uint16_t(0));
        return;
    }
    for (std::size_t i = 0; i < count; ++i) {
        // Multiplied before dividing, so that values on a grid of span / 65535 map exactly.
        const double stored = std::round((valueAt(raw, i, samples) - range.min) * 65535.0 / span);
        destination[i] = std::uint16_t(std::clamp(stored, 0.0, 65535.0));
    }
}

SourceRange sourceRangeOf(FileSamples samples, const ValueRange& range) {
    return {fileSamplesName(samples), range.min, range.max};
}

}  // namespace tinviz::readers
