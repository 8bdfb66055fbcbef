#include "host/scene/json_input.h"

#include <algorithm>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "host/error.h"

namespace tinviz {

namespace {

// nlohmann reports a byte offset; people want line and column.
std::string lineColumn(const std::string& text, std::size_t byte) {
    std::size_t line = 1, column = 1;
    for (std::size_t i = 0; i < std::min(byte, text.size()); ++i) {
        if (text[i] == '\n') ++line, column = 1;
        else ++column;
    }
    return fmt::format("line {}, column {}", line, column);
}

}  // namespace

nlohmann::json parseJson(const std::string& text, const std::string& origin) {
    try {
        return nlohmann::json::parse(text);
    } catch (const nlohmann::json::parse_error& e) {
        // e.what() is "[json.exception.parse_error.101] parse error at line..., ...: detail"
        const std::string what = e.what();
        const auto colon = what.rfind(": ");
        throw Error(fmt::format("{}: JSON syntax error at {}: {}", origin, lineColumn(text, e.byte == 0 ? 0 : e.byte - 1),
                                colon == std::string::npos ? what : what.substr(colon + 2)));
    } catch (const nlohmann::json::exception& e) {
        // e.g. a number too large for a double ("1e999"): JSON has no infinities.
        const std::string what = e.what();
        const auto bracket = what.find("] ");
        throw Error(fmt::format("{}: JSON error: {}", origin, bracket == std::string::npos ? what : what.substr(bracket + 2)));
    }
}

std::string readTextFile(const std::string& path, const std::string& what) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(fmt::format("{}: cannot open {}", path, what));
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
}

}  // namespace tinviz
