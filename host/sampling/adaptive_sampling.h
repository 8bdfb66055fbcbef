#pragma once
// Adaptive image sampling (METHOD §6: Levoy's image-space coherence). Rays are cast on a
// coarse grid (every kAdaptiveGridSpacing-th pixel in x and y, plus the last column and row);
// a block whose corner rays differ by more than the tolerance — in any channel image or in the
// combined image, any RGB component — or whose rays disagree on whether they met material
// (some accumulated opacity in any channel), or whose other cast rays (a refined neighbour's, on
// the shared edges) stray from the corners' interpolation, or over which material projects
// although none of its rays met any, has every pixel cast (until 2026-12-24 through corners at
// spacing 2 first). The pixels of blocks that need no refinement are interpolated bilinearly
// from their block's corner rays, per channel image and for the combined image.
//
// The refinement is decided and interpolated here, once, for both casters: each supplies only
// a function that casts a list of pixels (the reference ray by ray, the OpenCL renderer one
// kernel launch per level), so the two cannot drift apart. docs/decisions.md has the
// reasoning and the measured default tolerance.
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "host/io/image_io.h"
#include "tinviz_shared.h"

namespace tinviz {

inline constexpr int kAdaptiveGridSpacing = 4;

// A list of pixels to cast and, once cast, their results in list order.
struct PixelBatch {
    int channels = 0;
    std::vector<std::uint32_t> pixels;  // x | y << 16 (images are at most 16384 wide)
    // Filled by the caster:
    std::vector<float> channel_rgb;  // [(l · count + i) · 3 + c]: channel l's composite
    std::vector<float> combined;     // [i · 3 + c]
    std::vector<float> opacity;      // [i]: 1 − min over channels of the transmittance left
    std::size_t size() const { return pixels.size(); }
    static std::uint32_t pack(int x, int y) { return std::uint32_t(x) | (std::uint32_t(y) << 16); }
    static int x(std::uint32_t p) { return int(p & 0xffffu); }
    static int y(std::uint32_t p) { return int(p >> 16); }
};

// Casts batch.pixels and fills the result arrays (sized for batch.size()).
using CastPixels = std::function<void(PixelBatch& batch)>;

// The pixels onto which material may project: the screen rectangles (one pixel wider each
// way) of every 8×8×8 group of cells with an occupied cell (host/accel's occupiedCells, bit
// set = the cell may contribute), 1 per pixel of the camera's frame; everything where such a
// group reaches behind the eye. Conservative: a pixel left 0 sees no material.
std::vector<std::uint8_t> materialFootprint(const std::vector<std::uint8_t>& cell_masks, const std::array<int, 3>& cells,
                                            const float spacing_um[3], const TzCamera& camera);

// Renders a width × height frame of `channels` channels adaptively; `tolerance` per colour
// component in [0, 1]. `footprint` (materialFootprint, may be null) adds a test for the
// material the corners miss: a block whose four corners all met none, but over which some
// material projects, is refined too (small puncta between the corner rays would otherwise
// vanish). result.rays_cast counts the rays actually cast.
RenderResult renderAdaptive(int width, int height, int channels, double tolerance, const CastPixels& cast,
                            const std::vector<std::uint8_t>* footprint = nullptr);

// The rays of the coarse grid alone: what a frame with nothing to refine costs.
std::int64_t adaptiveCoarseRayCount(int width, int height);

// Issue 9's bound on an adaptive frame against the exact one, in every channel image and in the
// combined image (per pixel the largest RGB difference of values clamped to [0, 1], as
// pixelDifference measures it, in 1/255): at least `share_within` of the pixels within
// `within`, none beyond `worst`.
struct AdaptiveErrorBound {
    double within = 2, worst = 16, share_within = 0.99;
};

// The least any refinement of the coarse grid must cast (the bench's adaptive_bound column):
// knowing the exact frame, which no refinement does, a block is left to interpolation where
// its corners' bilinear interpolation meets `bound` — every block whose pixels all stay within
// bound.within, then, fewest pixels beyond it first, those whose pixels stay within bound.worst
// while every image keeps its share — and every pixel of the other blocks is cast. Returns the
// coarse grid and those pixels (PixelBatch::pack). A refinement that meets the bound must cast
// nearly all of them: each block left here has a pixel beyond bound.worst, or more pixels
// beyond bound.within than the share left allows (spent greedily, cheapest blocks first, so
// the list is close to the least, not proven the least).
std::vector<std::uint32_t> perfectRefinement(const RenderResult& exact, const AdaptiveErrorBound& bound = {});

// Casts `pixels` (which hold the coarse grid) in one pass and interpolates every other pixel
// from its block's corners, as renderAdaptive interpolates its leaves.
RenderResult renderListed(int width, int height, int channels, const std::vector<std::uint32_t>& pixels,
                          const CastPixels& cast);

}  // namespace tinviz
