#include "tests/support/image_compare.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <vector>

#include <fmt/format.h>

namespace tinviz::test {

ImageComparison compareImages(const Image& reference, const Image& result, const std::string& name,
                              const ImageTolerance& tol) {
    ImageComparison c;
    if (reference.width != result.width || reference.height != result.height) {
        c.report = fmt::format("{}: sizes differ: reference {}x{}, result {}x{}", name, reference.width,
                               reference.height, result.width, result.height);
        return c;
    }
    struct Bad {
        double diff;
        int x, y;
    };
    std::vector<Bad> worst_pixels;
    std::size_t agree = 0;
    double sum_abs = 0, sum_signed = 0;
    Image diff(reference.width, reference.height);
    for (int y = 0; y < reference.height; ++y)
        for (int x = 0; x < reference.width; ++x) {
            double pixel_worst = 0;
            for (int k = 0; k < 3; ++k) {
                const double d = double(result.pixel(x, y)[k]) - double(reference.pixel(x, y)[k]);
                pixel_worst = std::max(pixel_worst, std::abs(d));
                sum_abs += std::abs(d);
                sum_signed += d;
                diff.pixel(x, y)[k] = float(std::min(1.0, std::abs(d) * 32));
            }
            c.worst = std::max(c.worst, pixel_worst);
            if (pixel_worst <= tol.pixel) ++agree;
            else worst_pixels.push_back({pixel_worst, x, y});
        }
    const double components = double(reference.rgb.size());
    c.agree_fraction = double(agree) / double(std::size_t(reference.width) * std::size_t(reference.height));
    c.mean = sum_abs / components;
    c.signed_mean = sum_signed / components;
    c.passed = c.agree_fraction >= tol.agree_fraction && c.worst <= tol.worst && c.mean <= tol.mean &&
               std::abs(c.signed_mean) <= tol.signed_mean;
    c.report = fmt::format("{}: {:.4f}% of pixels within {:.2f}/255 (need {:.2f}%), worst {:.2f}/255 (max {:.2f}), "
                           "mean {:.4f}/255 (max {:.2f}), signed mean {:+.4f}/255 (max {:.2f})",
                           name, 100 * c.agree_fraction, tol.pixel * 255, 100 * tol.agree_fraction, c.worst * 255,
                           tol.worst * 255, c.mean * 255, tol.mean * 255, c.signed_mean * 255, tol.signed_mean * 255);
    if (!c.passed) {
        std::sort(worst_pixels.begin(), worst_pixels.end(), [](const Bad& a, const Bad& b) { return a.diff > b.diff; });
        for (std::size_t i = 0; i < std::min<std::size_t>(5, worst_pixels.size()); ++i) {
            const auto& b = worst_pixels[i];
            c.report += fmt::format("\n  ({}, {}): reference ({:.4f} {:.4f} {:.4f}) result ({:.4f} {:.4f} {:.4f})", b.x,
                                    b.y, reference.pixel(b.x, b.y)[0], reference.pixel(b.x, b.y)[1],
                                    reference.pixel(b.x, b.y)[2], result.pixel(b.x, b.y)[0], result.pixel(b.x, b.y)[1],
                                    result.pixel(b.x, b.y)[2]);
        }
        const std::filesystem::path dir = std::filesystem::path(TINVIZ_TEST_TMP_DIR) / "failures";
        std::filesystem::create_directories(dir);
        const std::string stem = (dir / name).string();
        writeImagesAtomically({{stem + "_reference.png", &reference}, {stem + "_result.png", &result},
                               {stem + "_diff.png", &diff}});
        c.report += "\n  images: " + stem + "_{reference,result,diff}.png";
    }
    return c;
}

}  // namespace tinviz::test
