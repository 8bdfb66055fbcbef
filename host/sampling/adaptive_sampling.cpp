#include "host/sampling/adaptive_sampling.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "host/error.h"

namespace tinviz {

namespace {

// The coarse grid's positions along one axis: every spacing-th pixel, and the last.
std::vector<int> gridPositions(int size, int spacing) {
    std::vector<int> p;
    for (int i = 0; i < size; i += spacing) p.push_back(i);
    if (p.back() != size - 1) p.push_back(size - 1);
    return p;
}

struct Block {
    int x0, y0, x1, y1;  // corner pixels, all cast; x0 <= x1, y0 <= y1
};

// The coarse grid's blocks in row-major order (a frame one pixel wide or high: one block per
// grid position along the other axis).
std::vector<Block> coarseBlocks(const std::vector<int>& xs, const std::vector<int>& ys) {
    std::vector<Block> blocks;
    for (std::size_t j = 0; j + 1 < ys.size() || (ys.size() == 1 && j == 0); ++j)
        for (std::size_t i = 0; i + 1 < xs.size() || (xs.size() == 1 && i == 0); ++i) {
            const int x1 = xs.size() == 1 ? xs[0] : xs[i + 1], y1 = ys.size() == 1 ? ys[0] : ys[j + 1];
            blocks.push_back({xs[i], ys[j], x1, y1});
        }
    return blocks;
}

// The frame being built: every pixel's results, and which pixels were cast.
class Frame {
public:
    Frame(int w, int h, int channels, const std::vector<std::uint8_t>* footprint)
        : w_(w), h_(h), channels_(channels), cast_(std::size_t(w) * std::size_t(h), 0), footprint_(footprint) {
        result_.channels.assign(std::size_t(channels), Image(w, h));
        result_.combined = Image(w, h);
        opacity_.assign(std::size_t(w) * std::size_t(h), 0.0f);
    }

    bool isCast(int x, int y) const { return cast_[index(x, y)] != 0; }

    // Whether the last pass cast any of the block's pixels: only then can its test change.
    bool castInLastPass(const Block& b) const {
        for (int y = b.y0; y <= b.y1; ++y)
            for (int x = b.x0; x <= b.x1; ++x)
                if (cast_[index(x, y)] == passes_) return true;
        return false;
    }

    // Queues a pixel for the next pass unless it was cast or queued already.
    void request(int x, int y, PixelBatch& batch) {
        std::uint16_t& state = cast_[index(x, y)];
        if (state) return;
        state = std::uint16_t(passes_ + 1);
        batch.pixels.push_back(PixelBatch::pack(x, y));
    }

    void castBatch(PixelBatch& batch, const CastPixels& cast) {
        const std::size_t n = batch.size();
        if (n == 0) return;
        batch.channels = channels_;
        // In tiles of the grid's spacing, row by row within each: a refined block's pixels come
        // one after the other, so a packet's lanes are neighbours (in row order a packet of the
        // list spanned a strip across blocks: docs/performance.md, "Adaptive sampling in tiles").
        // Two stable counting sorts (least significant key first): by the place in the tile,
        // then by the tile. A comparison sort of the list took 2 % of an adaptive frame.
        {
            constexpr int s = kAdaptiveGridSpacing;
            const int tiles_x = (w_ + s - 1) / s, tiles = tiles_x * ((h_ + s - 1) / s);
            const auto place = [](std::uint32_t p) { return int(PixelBatch::y(p) % s) * s + int(PixelBatch::x(p) % s); };
            const auto tile = [&](std::uint32_t p) { return (PixelBatch::y(p) / s) * tiles_x + PixelBatch::x(p) / s; };
            std::vector<std::uint32_t> sorted(n);
            const auto countingSort = [&](int keys, const auto& key, std::vector<std::uint32_t>& from,
                                          std::vector<std::uint32_t>& to) {
                std::vector<std::size_t> start(std::size_t(keys) + 1, 0);
                for (std::uint32_t p : from) ++start[std::size_t(key(p)) + 1];
                for (int k = 0; k < keys; ++k) start[std::size_t(k) + 1] += start[std::size_t(k)];
                for (std::uint32_t p : from) to[start[std::size_t(key(p))]++] = p;
            };
            countingSort(s * s, place, batch.pixels, sorted);
            countingSort(tiles, tile, sorted, batch.pixels);
        }
        batch.channel_rgb.assign(n * 3 * std::size_t(channels_), 0.0f);
        batch.combined.assign(n * 3, 0.0f);
        batch.opacity.assign(n, 0.0f);
        cast(batch);
        for (std::size_t i = 0; i < n; ++i) {
            const int x = PixelBatch::x(batch.pixels[i]), y = PixelBatch::y(batch.pixels[i]);
            for (int l = 0; l < channels_; ++l)
                std::copy_n(&batch.channel_rgb[(std::size_t(l) * n + i) * 3], 3, result_.channels[l].pixel(x, y));
            std::copy_n(&batch.combined[i * 3], 3, result_.combined.pixel(x, y));
            opacity_[index(x, y)] = batch.opacity[i];
        }
        result_.rays_cast += static_cast<long long>(n);
        batch.pixels.clear();
        ++passes_;
    }

    // Levoy's test on a block, made on every ray cast in it so far: its four corners, and
    // whatever a refined neighbour cast on the shared edges. Refine
    // when the corners differ by more than the tolerance in any image and component, when
    // another cast ray differs from the corners' bilinear interpolation by more, when the
    // cast rays disagree on meeting material, or when all met none but the material's
    // footprint reaches into the block.
    bool needsRefinement(const Block& b, float tolerance) const {
        const int xs[4] = {b.x0, b.x1, b.x0, b.x1}, ys[4] = {b.y0, b.y0, b.y1, b.y1};
        int material = 0, rays = 0;
        for (int y = b.y0; y <= b.y1; ++y)
            for (int x = b.x0; x <= b.x1; ++x)
                if (isCast(x, y)) {
                    ++rays;
                    material += opacity_[index(x, y)] > 0.0f ? 1 : 0;
                }
        if (material != 0 && material != rays) return true;  // an edge of the material passes here
        if (material == 0 && footprint_) {  // material may lie between the rays
            for (int y = b.y0; y <= b.y1; ++y)
                for (int x = b.x0; x <= b.x1; ++x)
                    if ((*footprint_)[index(x, y)]) return true;
        }
        const float dx = float(std::max(b.x1 - b.x0, 1)), dy = float(std::max(b.y1 - b.y0, 1));
        const auto differs = [&](const Image& image) {
            for (int c = 0; c < 3; ++c) {
                float lo = image.pixel(xs[0], ys[0])[c], hi = lo;
                for (int n = 1; n < 4; ++n) {
                    const float v = image.pixel(xs[n], ys[n])[c];
                    lo = std::min(lo, v);
                    hi = std::max(hi, v);
                }
                if (hi - lo > tolerance) return true;
            }
            if (rays == 4 || (b.x1 - b.x0 <= 1 && b.y1 - b.y0 <= 1)) return false;
            for (int y = b.y0; y <= b.y1; ++y)
                for (int x = b.x0; x <= b.x1; ++x) {
                    if (!isCast(x, y)) continue;
                    float expected[3];
                    bilinear(image, b, float(x - b.x0) / dx, float(y - b.y0) / dy, expected);
                    for (int c = 0; c < 3; ++c)
                        if (std::fabs(image.pixel(x, y)[c] - expected[c]) > tolerance) return true;
                }
            return false;
        };
        for (const Image& image : result_.channels)
            if (differs(image)) return true;
        return differs(result_.combined);
    }

    // The block's corners interpolated at (fx, fy) ∈ [0, 1]²: two nested lerps, so that equal
    // corners give exactly their value.
    static void bilinear(const Image& image, const Block& b, float fx, float fy, float out[3]) {
        const float* c00 = image.pixel(b.x0, b.y0);
        const float* c10 = image.pixel(b.x1, b.y0);
        const float* c01 = image.pixel(b.x0, b.y1);
        const float* c11 = image.pixel(b.x1, b.y1);
        for (int c = 0; c < 3; ++c) {
            const float top = c00[c] + (c10[c] - c00[c]) * fx;
            const float bottom = c01[c] + (c11[c] - c01[c]) * fx;
            out[c] = top + (bottom - top) * fy;
        }
    }

    // Fills the block's pixels that were not cast from its corners.
    void interpolate(const Block& b) {
        const float dx = float(std::max(b.x1 - b.x0, 1)), dy = float(std::max(b.y1 - b.y0, 1));
        const auto fill = [&](Image& image) {
            for (int y = b.y0; y <= b.y1; ++y)
                for (int x = b.x0; x <= b.x1; ++x)
                    if (!isCast(x, y)) bilinear(image, b, float(x - b.x0) / dx, float(y - b.y0) / dy, image.pixel(x, y));
        };
        for (Image& image : result_.channels) fill(image);
        fill(result_.combined);
    }

    RenderResult take() { return std::move(result_); }

private:
    std::size_t index(int x, int y) const { return std::size_t(y) * std::size_t(w_) + std::size_t(x); }

    int w_, h_, channels_;
    std::vector<std::uint16_t> cast_;  // the pass that cast the pixel (or will), from 1; 0: not cast
    std::uint16_t passes_ = 0;         // passes cast so far
    std::vector<float> opacity_;
    const std::vector<std::uint8_t>* footprint_;
    RenderResult result_;
};

}  // namespace

std::int64_t adaptiveCoarseRayCount(int width, int height) {
    return std::int64_t(gridPositions(width, kAdaptiveGridSpacing).size()) *
           std::int64_t(gridPositions(height, kAdaptiveGridSpacing).size());
}

std::vector<std::uint8_t> materialFootprint(const std::vector<std::uint8_t>& cell_masks, const std::array<int, 3>& cells,
                                            const float spacing_um[3], const TzCamera& camera) {
    const int w = camera.width, h = camera.height;
    std::vector<std::uint8_t> mask(std::size_t(w) * std::size_t(h), 0);
    // The rectangles are summed into a difference array (+1 at a rectangle's top-left corner,
    // −1 past its right and bottom edges, +1 past both), whose prefix sums count the rectangles
    // over each pixel: one pass over the frame, where filling each rectangle cost a group's
    // whole screen area (3.5 % of an adaptive frame's samples, docs/performance.md).
    const std::size_t dw = std::size_t(w) + 1;
    std::vector<std::int32_t> cover(dw * (std::size_t(h) + 1), 0);
    constexpr int kGroup = 8;
    const float f[3] = {camera.forward[0], camera.forward[1], camera.forward[2]};
    const float* right = camera.right;
    const float* up = camera.up;
    const float r2 = right[0] * right[0] + right[1] * right[1] + right[2] * right[2];
    const float u2 = up[0] * up[0] + up[1] * up[1] + up[2] * up[2];
    for (int gk = 0; gk < cells[2]; gk += kGroup)
        for (int gj = 0; gj < cells[1]; gj += kGroup)
            for (int gi = 0; gi < cells[0]; gi += kGroup) {
                const int hi[3] = {std::min(gi + kGroup, cells[0]), std::min(gj + kGroup, cells[1]),
                                   std::min(gk + kGroup, cells[2])};
                bool occupied = false;
                for (int k = gk; k < hi[2] && !occupied; ++k)
                    for (int j = gj; j < hi[1] && !occupied; ++j)
                        for (int i = gi; i < hi[0] && !occupied; ++i)
                            occupied = cell_masks[(std::size_t(k) * std::size_t(cells[1]) + std::size_t(j)) *
                                                      std::size_t(cells[0]) + std::size_t(i)] != 0;
                if (!occupied) continue;
                // The group's box (µm) projected: its corners' image positions (TzCamera).
                const int lo[3] = {gi, gj, gk};
                float min_x = 1e30f, max_x = -1e30f, min_y = 1e30f, max_y = -1e30f;
                int behind = 0;
                for (int n = 0; n < 8; ++n) {
                    float v[3];
                    for (int a = 0; a < 3; ++a)
                        v[a] = float((n >> a) & 1 ? hi[a] : lo[a]) * spacing_um[a] - camera.eye[a];
                    const float z = v[0] * f[0] + v[1] * f[1] + v[2] * f[2];
                    if (z <= 1e-6f) {
                        ++behind;
                        continue;
                    }
                    const float sx = (v[0] * right[0] + v[1] * right[1] + v[2] * right[2]) / (r2 * z);
                    const float sy = (v[0] * up[0] + v[1] * up[1] + v[2] * up[2]) / (u2 * z);
                    const float px = (sx + 1.0f) * 0.5f * float(w), py = (1.0f - sy) * 0.5f * float(h);
                    min_x = std::min(min_x, px), max_x = std::max(max_x, px);
                    min_y = std::min(min_y, py), max_y = std::max(max_y, py);
                }
                if (behind == 8) continue;  // wholly behind the eye: unseen
                if (behind > 0) {           // around the eye: it may cover anything
                    std::fill(mask.begin(), mask.end(), std::uint8_t(1));
                    return mask;
                }
                const auto clampPx = [](float p, int size) { return std::min(std::max(p, -2.0f), float(size) + 2.0f); };
                const int x0 = std::max(int(std::floor(clampPx(min_x, w))) - 1, 0);
                const int x1 = std::min(int(std::ceil(clampPx(max_x, w))) + 1, w - 1);
                const int y0 = std::max(int(std::floor(clampPx(min_y, h))) - 1, 0);
                const int y1 = std::min(int(std::ceil(clampPx(max_y, h))) + 1, h - 1);
                if (x0 > x1 || y0 > y1) continue;  // wholly off the frame
                cover[std::size_t(y0) * dw + std::size_t(x0)] += 1;
                cover[std::size_t(y0) * dw + std::size_t(x1) + 1] -= 1;
                cover[(std::size_t(y1) + 1) * dw + std::size_t(x0)] -= 1;
                cover[(std::size_t(y1) + 1) * dw + std::size_t(x1) + 1] += 1;
            }
    // Prefix sums along each row, then down each column: cover becomes the count of rectangles.
    for (int y = 0; y < h; ++y) {
        std::int32_t* row = &cover[std::size_t(y) * dw];
        for (int x = 1; x < w; ++x) row[x] += row[x - 1];
        if (y > 0)
            for (int x = 0; x < w; ++x) row[x] += row[x - std::ptrdiff_t(dw)];
        for (int x = 0; x < w; ++x) mask[std::size_t(y) * std::size_t(w) + std::size_t(x)] = row[x] > 0;
    }
    return mask;
}

RenderResult renderAdaptive(int width, int height, int channels, double tolerance, const CastPixels& cast,
                            const std::vector<std::uint8_t>* footprint) {
    Frame frame(width, height, channels, footprint);
    const float tol = float(tolerance);
    PixelBatch batch;

    // Level 0: the coarse grid, and its blocks in row-major order.
    const std::vector<int> xs = gridPositions(width, kAdaptiveGridSpacing);
    const std::vector<int> ys = gridPositions(height, kAdaptiveGridSpacing);
    for (int y : ys)
        for (int x : xs) frame.request(x, y, batch);
    frame.castBatch(batch, cast);
    std::vector<Block> pending = coarseBlocks(xs, ys);

    // Refinement in passes, so that each pass's new rays are cast in one batch. A block that
    // fails the test has every pixel cast (corners at spacing 2 first, as until 2026-12-24,
    // saved 1 % of the rays for a pass of their own: docs/performance.md); one that passes
    // becomes a leaf. The leaves are then tested again on the rays their refined neighbours
    // cast since (on the shared edges), and those that now fail are cast too, until none
    // changes. Then the leaves are interpolated.
    std::vector<Block> leaves;
    while (!pending.empty()) {
        for (const Block& b : pending) {
            if (b.x1 - b.x0 <= 1 && b.y1 - b.y0 <= 1) continue;  // every pixel is a corner
            if (!frame.needsRefinement(b, tol)) {
                leaves.push_back(b);
                continue;
            }
            for (int y = b.y0; y <= b.y1; ++y)
                for (int x = b.x0; x <= b.x1; ++x) frame.request(x, y, batch);
        }
        frame.castBatch(batch, cast);
        pending.clear();
        std::vector<Block> kept;
        // A leaf the pass cast no ray in would pass its test again (it passed on the same rays).
        for (const Block& b : leaves)
            (frame.castInLastPass(b) && frame.needsRefinement(b, tol) ? pending : kept).push_back(b);
        leaves = std::move(kept);
    }
    for (const Block& b : leaves) frame.interpolate(b);
    return frame.take();
}

std::vector<std::uint32_t> perfectRefinement(const RenderResult& exact, const AdaptiveErrorBound& bound) {
    const int w = exact.combined.width, h = exact.combined.height;
    std::vector<const Image*> images;
    for (const Image& image : exact.channels) images.push_back(&image);
    images.push_back(&exact.combined);
    const std::vector<int> xs = gridPositions(w, kAdaptiveGridSpacing), ys = gridPositions(h, kAdaptiveGridSpacing);
    const std::vector<Block> blocks = coarseBlocks(xs, ys);

    // Per block and image: the pixels its interpolation leaves beyond bound.within, and whether
    // any lies beyond bound.worst (Frame::bilinear's arithmetic, pixelDifference's measure).
    struct Cost {
        std::vector<int> beyond;  // per image
        int total = 0;
        bool allowed = true;      // nothing beyond bound.worst
    };
    std::vector<Cost> costs(blocks.size());
    for (std::size_t k = 0; k < blocks.size(); ++k) {
        const Block& b = blocks[k];
        Cost& cost = costs[k];
        cost.beyond.assign(images.size(), 0);
        const float dx = float(std::max(b.x1 - b.x0, 1)), dy = float(std::max(b.y1 - b.y0, 1));
        for (std::size_t m = 0; m < images.size(); ++m)
            for (int y = b.y0; y <= b.y1; ++y)
                for (int x = b.x0; x <= b.x1; ++x) {
                    float value[3];
                    Frame::bilinear(*images[m], b, float(x - b.x0) / dx, float(y - b.y0) / dy, value);
                    const double e = pixelError(value, images[m]->pixel(x, y));
                    if (e > bound.within) ++cost.beyond[m], ++cost.total;
                    if (e > bound.worst) cost.allowed = false;
                }
    }
    // Free blocks first (none beyond bound.within), then the cheapest, while every image keeps
    // its share. A pixel on a shared edge is counted in both blocks: the count can only be high.
    std::vector<std::size_t> order;
    for (std::size_t k = 0; k < blocks.size(); ++k)
        if (costs[k].allowed) order.push_back(k);
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return costs[a].total < costs[b].total; });
    const double budget = (1 - bound.share_within) * double(w) * double(h);
    std::vector<double> spent(images.size(), 0);
    std::vector<std::uint8_t> interpolated(blocks.size(), 0);
    for (std::size_t k : order) {
        bool fits = true;
        for (std::size_t m = 0; m < images.size(); ++m) fits = fits && spent[m] + costs[k].beyond[m] <= budget;
        if (!fits) continue;
        for (std::size_t m = 0; m < images.size(); ++m) spent[m] += costs[k].beyond[m];
        interpolated[k] = 1;
    }
    std::vector<std::uint8_t> cast(std::size_t(w) * std::size_t(h), 0);
    const auto at = [w](int x, int y) { return std::size_t(y) * std::size_t(w) + std::size_t(x); };
    for (int y : ys)
        for (int x : xs) cast[at(x, y)] = 1;
    for (std::size_t k = 0; k < blocks.size(); ++k)
        if (!interpolated[k])
            for (int y = blocks[k].y0; y <= blocks[k].y1; ++y)
                for (int x = blocks[k].x0; x <= blocks[k].x1; ++x) cast[at(x, y)] = 1;
    std::vector<std::uint32_t> pixels;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            if (cast[at(x, y)]) pixels.push_back(PixelBatch::pack(x, y));
    return pixels;
}

RenderResult renderListed(int width, int height, int channels, const std::vector<std::uint32_t>& pixels,
                          const CastPixels& cast) {
    Frame frame(width, height, channels, nullptr);
    PixelBatch batch;
    for (std::uint32_t p : pixels) {
        const int x = PixelBatch::x(p), y = PixelBatch::y(p);
        if (x >= width || y >= height)
            throw Error(fmt::format("renderListed: pixel ({}, {}) outside the {}x{} frame", x, y, width, height));
        frame.request(x, y, batch);
    }
    const std::vector<int> xs = gridPositions(width, kAdaptiveGridSpacing);
    const std::vector<int> ys = gridPositions(height, kAdaptiveGridSpacing);
    for (int y : ys)
        for (int x : xs)
            if (!frame.isCast(x, y))
                throw Error(fmt::format("renderListed: the list lacks the coarse grid's pixel ({}, {})", x, y));
    frame.castBatch(batch, cast);
    for (const Block& b : coarseBlocks(xs, ys)) frame.interpolate(b);
    return frame.take();
}

}  // namespace tinviz
