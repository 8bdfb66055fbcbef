#include "host/views/label_font.h"

#include <ft2build.h>
#include FT_FREETYPE_H

#include <filesystem>
#include <mutex>

namespace tinviz {

namespace {

// Where distributions put DejaVu Sans: Debian/Ubuntu, Arch, Fedora.
constexpr const char* kFontFiles[] = {
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
};

// One face for the process, opened on first use; FreeType faces are not thread-safe, so the
// mutex also guards every use (the viewer composes mosaics on several HTTP threads).
struct Font {
    std::mutex mutex;
    FT_Library library = nullptr;
    FT_Face face = nullptr;

    Font() {
        if (FT_Init_FreeType(&library) != 0) return;
        for (const char* file : kFontFiles) {
            std::error_code ec;
            if (std::filesystem::exists(file, ec) && FT_New_Face(library, file, 0, &face) == 0) return;
            face = nullptr;
        }
    }
};

Font& font() {
    static Font instance;  // never destroyed before exit: FreeType state needs no flushing
    return instance;
}

// The next code point of UTF-8 `text` at `i`, advancing `i`; a malformed byte stands for itself.
char32_t nextCodePoint(const std::string& text, std::size_t& i) {
    const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(text[k]); };
    const unsigned char lead = byte(i);
    const int extra = lead >= 0xF0 ? 3 : lead >= 0xE0 ? 2 : lead >= 0xC0 ? 1 : 0;
    if (extra == 0 || i + std::size_t(extra) >= text.size()) return char32_t(byte(i++));
    char32_t cp = char32_t(lead & (0x3F >> extra));
    for (int k = 1; k <= extra; ++k) {
        const unsigned char next = byte(i + std::size_t(k));
        if ((next & 0xC0) != 0x80) return char32_t(byte(i++));
        cp = (cp << 6) | char32_t(next & 0x3F);
    }
    i += std::size_t(extra) + 1;
    return cp;
}

}  // namespace

bool drawLabel(Image& image, int x, int y, const std::string& text, int pixel_size, const std::array<float, 3>& colour) {
    Font& f = font();
    std::lock_guard lock(f.mutex);
    if (!f.face || FT_Set_Pixel_Sizes(f.face, 0, FT_UInt(pixel_size)) != 0) return false;
    int pen = x;
    for (std::size_t i = 0; i < text.size();) {
        const char32_t cp = nextCodePoint(text, i);
        if (FT_Load_Char(f.face, FT_ULong(cp), FT_LOAD_RENDER) != 0) continue;
        const FT_GlyphSlot glyph = f.face->glyph;
        const FT_Bitmap& bitmap = glyph->bitmap;
        for (unsigned row = 0; row < bitmap.rows; ++row) {
            const int py = y - glyph->bitmap_top + int(row);
            if (py < 0 || py >= image.height) continue;
            for (unsigned col = 0; col < bitmap.width; ++col) {
                const int px = pen + glyph->bitmap_left + int(col);
                if (px < 0 || px >= image.width) continue;
                const float a = float(bitmap.buffer[std::ptrdiff_t(row) * bitmap.pitch + col]) / 255.0f;
                float* p = image.pixel(px, py);
                for (int c = 0; c < 3; ++c) p[c] = colour[std::size_t(c)] * a + p[c] * (1 - a);
            }
        }
        pen += int(glyph->advance.x >> 6);  // 26.6 fixed point
    }
    return true;
}

}  // namespace tinviz
