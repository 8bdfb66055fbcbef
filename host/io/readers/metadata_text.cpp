#include "host/io/readers/metadata_text.h"

#include <cctype>
#include <charconv>
#include <cmath>

namespace tinviz::readers {

std::string toLower(std::string_view text) {
    std::string lower(text);
    for (char& ch : lower) ch = char(std::tolower(static_cast<unsigned char>(ch)));
    return lower;
}

std::string_view trim(std::string_view text) {
    const auto first = text.find_first_not_of(" \t\r\n");
    if (first == std::string_view::npos) return {};
    const auto last = text.find_last_not_of(" \t\r\n");
    return text.substr(first, last - first + 1);
}

std::optional<double> parseDouble(std::string_view text) {
    text = trim(text);
    double value = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
    return value;
}

std::optional<std::uint64_t> parseCount(std::string_view text) {
    text = trim(text);
    std::uint64_t value = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
    return value;
}

std::optional<double> micronsPerUnit(std::string_view unit) {
    const std::string u = toLower(trim(unit));
    if (u == "micron" || u == "microns" || u == "um" || u == "\xC2\xB5m" || u == "\xB5m" ||
        u == "\xCE\xBCm" || u == "\\u00b5m" || u == "micrometer" || u == "micrometre" ||
        u == "micrometers" || u == "micrometres")
        return 1.0;
    if (u == "nm" || u == "nanometer" || u == "nanometre" || u == "nanometers") return 1e-3;
    if (u == "pm") return 1e-6;
    if (u == "\xC3\x85" || u == "\xE2\x84\xAB" || u == "\xC5" || u == "angstrom") return 1e-4;
    if (u == "mm" || u == "millimeter" || u == "millimetre") return 1e3;
    if (u == "cm" || u == "centimeter" || u == "centimetre") return 1e4;
    if (u == "m" || u == "meter" || u == "metre") return 1e6;
    if (u == "in" || u == "inch" || u == "inches") return 25400.0;
    return std::nullopt;
}

bool usable(double spacing) { return std::isfinite(spacing) && spacing > 0; }

}  // namespace tinviz::readers
