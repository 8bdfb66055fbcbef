#include "host/io/tiff_messages.h"

#include <algorithm>
#include <cstdarg>
#include <cstdio>

#include <spdlog/spdlog.h>

namespace tinviz::tiff {

namespace {

// libtiff's module is a function name or the file name; the latter our messages give anyway.
std::string format(const std::string& path, const char* module, const char* fmt, va_list args) {
    va_list copy;
    va_copy(copy, args);
    const int length = std::vsnprintf(nullptr, 0, fmt, copy);
    va_end(copy);
    std::string text(std::size_t(std::max(length, 0)), '\0');
    if (length > 0) std::vsnprintf(text.data(), text.size() + 1, fmt, args);
    if (module && *module && path != module) text = std::string(module) + ": " + text;
    std::replace(text.begin(), text.end(), '\n', ' ');
    std::replace(text.begin(), text.end(), '\r', ' ');
    while (!text.empty() && text.back() == ' ') text.pop_back();
    return text;
}

int onError(TIFF*, void* user_data, const char* module, const char* fmt, va_list args) {
    auto* messages = static_cast<Messages*>(user_data);
    messages->last_error = format(messages->path, module, fmt, args);
    spdlog::debug("{}: libtiff error: {}", messages->path, messages->last_error);
    return 1;  // handled: libtiff's default handler must not print
}

int onWarning(TIFF*, void* user_data, const char* module, const char* fmt, va_list args) {
    const std::string& path = static_cast<Messages*>(user_data)->path;
    spdlog::debug("{}: libtiff warning: {}", path, format(path, module, fmt, args));
    return 1;
}

}  // namespace

OpenOptions openOptions(Messages* messages) {
    OpenOptions options(TIFFOpenOptionsAlloc(), &TIFFOpenOptionsFree);
    TIFFOpenOptionsSetErrorHandlerExtR(options.get(), onError, messages);
    TIFFOpenOptionsSetWarningHandlerExtR(options.get(), onWarning, messages);
    return options;
}

}  // namespace tinviz::tiff
