#pragma once
// What the readers of ImageJ and OME metadata share: trimming, numbers that must be whole
// text, and the names of length units these tools write.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace tinviz::readers {

std::string toLower(std::string_view text);
std::string_view trim(std::string_view text);

// The number the whole (trimmed) text spells, or nothing: "12abc" is not 12.
std::optional<double> parseDouble(std::string_view text);
std::optional<std::uint64_t> parseCount(std::string_view text);

// Micrometres per unit of length, for the unit names ImageJ and OME write; nothing for
// "pixel" and for anything that is not a length.
std::optional<double> micronsPerUnit(std::string_view unit);

// A spacing or size that can be used at all: finite and positive.
bool usable(double spacing);

}  // namespace tinviz::readers
