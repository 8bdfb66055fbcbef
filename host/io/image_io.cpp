#include "host/io/image_io.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <mutex>
#include <set>
#include <system_error>
#include <thread>
#include <unistd.h>

#include <fmt/format.h>

#include "host/error.h"
#include "host/io/png_io.h"
#include "host/io/tiff_writer.h"
#include "host/oiio/oiio_module.h"
#include "host/views/label_font.h"

namespace tinviz {

namespace fs = std::filesystem;

Image mosaic(const std::vector<const Image*>& views, const std::vector<std::string>& labels) {
    if (views.empty()) return {};
    const int n = int(views.size());
    const int columns = n <= 4 ? n : (n + 1) / 2;
    const int rows = (n + columns - 1) / columns;
    const int gap = 4;  // a dark-grey gutter keeps black backgrounds of neighbours apart
    const int w = views[0]->width, h = views[0]->height;
    Image out(columns * w + (columns - 1) * gap, rows * h + (rows - 1) * gap);
    std::fill(out.rgb.begin(), out.rgb.end(), 0.25f);
    for (int v = 0; v < n; ++v) {
        const int ox = (v % columns) * (w + gap), oy = (v / columns) * (h + gap);
        for (int y = 0; y < h; ++y)
            std::copy_n(views[v]->pixel(0, y), std::size_t(w) * 3, out.pixel(ox, oy + y));
    }
    // Labels are a convenience: without a usable font the mosaic is still complete.
    const int font_px = std::clamp(h / 20, 10, 32);
    for (int v = 0; v < n && v < int(labels.size()); ++v) {
        const int ox = (v % columns) * (w + gap), oy = (v / columns) * (h + gap);
        drawLabel(out, ox + font_px / 2, oy + font_px + font_px / 4, labels[std::size_t(v)], font_px, {1, 1, 1});
    }
    return out;
}

double pixelError(const float* a, const float* b) {
    const auto clamp = [](float v) { return std::min(std::max(double(v), 0.0), 1.0); };
    double e = 0;
    for (int c = 0; c < 3; ++c) e = std::max(e, std::abs(clamp(a[c]) - clamp(b[c])) * 255);
    return e;
}

PixelDifference pixelDifference(const Image& a, const Image& b) {
    if (a.width != b.width || a.height != b.height)
        throw Error(fmt::format("pixelDifference: images of {}x{} and {}x{}", a.width, a.height, b.width, b.height));
    PixelDifference d;
    const std::size_t n = a.rgb.size() / 3;
    for (std::size_t i = 0; i < n; ++i) {
        const double e = pixelError(&a.rgb[3 * i], &b.rgb[3 * i]);
        d.within1 += e <= 1;
        d.within2 += e <= 2;
        d.within4 += e <= 4;
        d.within8 += e <= 8;
        d.worst = std::max(d.worst, e);
    }
    if (n > 0) d.within1 /= double(n), d.within2 /= double(n), d.within4 /= double(n), d.within8 /= double(n);
    return d;
}

std::vector<unsigned char> toRgb8(const Image& image) {
    std::vector<unsigned char> pixels(image.rgb.size());
    for (std::size_t i = 0; i < pixels.size(); ++i)
        pixels[i] = static_cast<unsigned char>(std::clamp(image.rgb[i], 0.0f, 1.0f) * 255.0f + 0.5f);
    return pixels;
}

namespace {

std::vector<std::uint16_t> toRgb16(const Image& image) {
    std::vector<std::uint16_t> pixels(image.rgb.size());
    for (std::size_t i = 0; i < pixels.size(); ++i)
        pixels[i] = static_cast<std::uint16_t>(std::clamp(image.rgb[i], 0.0f, 1.0f) * 65535.0f + 0.5f);
    return pixels;
}

Image fromPng(const PngPixels& png) {
    Image image(png.width, png.height);
    const float scale = png.bit_depth == 16 ? 1.0f / 65535.0f : 1.0f / 255.0f;
    for (std::size_t i = 0; i < std::size_t(png.width) * std::size_t(png.height); ++i)
        for (int c = 0; c < 3; ++c)
            image.rgb[i * 3 + std::size_t(c)] =
                float(png.samples[i * std::size_t(png.channels) + std::size_t(std::min(c, png.channels - 1))]) * scale;
    return image;
}

std::string lowerExtension(const std::string& path) {
    std::string ext = fs::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return ext;
}

// PNG through libpng, TIFF through libtiff, both already linked; only EXR needs the module.
void writeOne(const std::string& path, const std::string& tmp, const Image& image) {
    const std::string ext = lowerExtension(path);
    if (ext == ".png") {
        // Fast: encoding was the largest cost of a render process after its frame.
        writePngRgb8(tmp, toRgb8(image).data(), image.width, image.height, PngCompression::Fast);
    } else if (ext == ".tif" || ext == ".tiff") {
        writeRgb16Tiff(tmp, image.width, image.height, toRgb16(image).data());
    } else if (ext == ".exr") {
        oiioModule().writeExr(tmp, image);
    } else {
        throw Error(path + ": unsupported image extension (use .png, .tif or .exr)");
    }
}

// This machine's name as it goes into temporary files' names: letters, digits, '.' and '-'.
const std::string& hostTag() {
    static const std::string tag = [] {
        char name[256] = {};
        if (gethostname(name, sizeof name - 1) != 0 || !name[0]) return std::string("localhost");
        std::string t;
        for (const char* c = name; *c; ++c)
            t += std::isalnum(static_cast<unsigned char>(*c)) || *c == '.' || *c == '-' ? *c : '_';
        return t;
    }();
    return tag;
}

bool processAlive(long pid) { return pid > 0 && (kill(pid_t(pid), 0) == 0 || errno == EPERM); }

}  // namespace

std::string temporaryPathFor(const std::string& target) {
    const fs::path p(target);
    return (p.parent_path() / fmt::format(".{}.tmp-{}-{}", p.filename().string(), hostTag(), getpid())).string();
}

int removeStaleTemporaries(const std::string& folder) {
    // ".NAME.tmp-HOST-PID", or ".NAME.tmp-HOST-PID.EXT" for a movie (ffmpeg picks the format by
    // the extension).
    const std::string marker = ".tmp-" + hostTag() + "-";
    int removed = 0;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(folder.empty() ? "." : folder, ec)) {
        const std::string name = entry.path().filename().string();
        const std::size_t at = name.rfind(marker);
        if (name.empty() || name[0] != '.' || at == std::string::npos) continue;
        const std::string rest = name.substr(at + marker.size());
        const std::string digits = rest.substr(0, rest.find('.'));
        if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos || digits.size() > 9) continue;
        if (processAlive(std::stol(digits))) continue;  // its writer may still be writing
        std::error_code remove_error;
        if (fs::remove(entry.path(), remove_error)) ++removed;
    }
    return removed;
}

void writeImagesAtomically(const std::vector<std::pair<std::string, const Image*>>& files) {
    // Debris of killed writers on this machine goes first, once per folder and process.
    static std::mutex cleaned_mutex;
    static std::set<std::string> cleaned;
    std::vector<std::string> temps;
    for (const auto& [path, image] : files) {
        const std::string folder = fs::path(path).parent_path().string();
        {
            const std::lock_guard lock(cleaned_mutex);
            if (cleaned.insert(folder).second) removeStaleTemporaries(folder);
        }
        // The temporary keeps the folder (rename stays atomic) and is hidden from globs.
        temps.push_back(temporaryPathFor(path));
    }
    // Encoded on all cores: a render's PNGs (zlib, one thread each) took ~0.15 s one after the
    // other, most of what a render process adds to its frame (docs/performance.md, "Start-up").
    std::vector<std::exception_ptr> errors(files.size());
    std::atomic<std::size_t> next{0};
    const auto work = [&] {
        for (std::size_t i; (i = next++) < files.size();) {
            try {
                writeOne(files[i].first, temps[i], *files[i].second);
            } catch (...) {
                errors[i] = std::current_exception();
            }
        }
    };
    const std::size_t threads = std::min<std::size_t>(files.size(), std::max(1u, std::thread::hardware_concurrency()));
    std::vector<std::thread> workers;
    for (std::size_t t = 1; t < threads; ++t) workers.emplace_back(work);
    work();
    for (std::thread& w : workers) w.join();

    auto cleanup = [&] {
        std::error_code ec;
        for (const auto& t : temps) fs::remove(t, ec);
    };
    try {
        // The first failure in the caller's order, whichever thread met it first.
        for (const std::exception_ptr& e : errors)
            if (e) std::rethrow_exception(e);
        for (std::size_t i = 0; i < files.size(); ++i) {
            std::error_code ec;
            fs::rename(temps[i], files[i].first, ec);
            if (ec) throw Error(files[i].first + ": cannot rename the written image into place: " + ec.message());
        }
    } catch (...) {
        cleanup();
        throw;
    }
}

std::vector<unsigned char> encodeImage(const Image& image, ImageEncoding encoding, int jpeg_quality) {
    if (encoding == ImageEncoding::Jpeg) return oiioModule().encodeJpeg(image, jpeg_quality);
    // Speed over size: the viewer encodes every full frame while the user waits (PngCompression).
    return encodePngRgb8(toRgb8(image).data(), image.width, image.height, PngCompression::Fast);
}

Image decodeImage(const std::vector<unsigned char>& bytes) {
    if (looksLikePng(bytes)) return fromPng(decodePng(bytes));
    return oiioModule().decodeJpeg(bytes);
}

Image readImage(const std::string& path) {
    if (lowerExtension(path) == ".png") return fromPng(readPng(path));
    return oiioModule().readImage(path);
}

}  // namespace tinviz
