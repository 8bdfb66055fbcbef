// Tests of the acceleration encodings (METHOD §6): E9 bricking, homogeneous-cell flags,
// occupancy under a classification, and the empty-space distance field, each against a
// brute-force computation of what it encodes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>

#include "host/accel/acceleration.h"
#include "host/accel/pyramid.h"
#include "tests/support/test_volumes.h"
#include "host/error.h"

namespace {

using namespace tinviz;

using test::makeVolume;

bool flag(const std::vector<std::uint32_t>& flags, std::size_t cell) {
    return (flags[cell / 32] >> (cell % 32)) & 1u;
}

// ---------------------------------------------------------------------------------------
// E9 bricking.

TEST(BrickLayout, AddressesAreABijectionOntoThePaddedRange) {
    for (int c : {4, 8, 12}) {
        for (const std::array<int, 3> size :
             {std::array<int, 3>{2 * c, 3 * c, c}, std::array<int, 3>{2 * c + 1, 5, 3 * c - 1},
              std::array<int, 3>{1, c + 3, 2 * c}}) {
            const BrickLayout layout = BrickLayout::make(size, c);
            const std::string what = "C " + std::to_string(c) + ", size " + std::to_string(size[0]) + "x" +
                                     std::to_string(size[1]) + "x" + std::to_string(size[2]);
            std::size_t expected = 1;
            for (int a = 0; a < 3; ++a) {
                EXPECT_EQ(layout.padded_size[a] % c, 0) << what;
                EXPECT_GE(layout.padded_size[a], size[a]) << what;
                EXPECT_LT(layout.padded_size[a] - size[a], c) << what;
                expected *= std::size_t(layout.padded_size[a]);
            }
            ASSERT_EQ(layout.paddedVoxelCount(), expected) << what;
            std::vector<int> hits(expected, 0);
            for (int z = 0; z < layout.padded_size[2]; ++z)
                for (int y = 0; y < layout.padded_size[1]; ++y)
                    for (int x = 0; x < layout.padded_size[0]; ++x) {
                        const std::uint32_t addr = layout.address(x, y, z);
                        ASSERT_LT(addr, expected) << what;
                        ++hits[addr];
                    }
            EXPECT_TRUE(std::all_of(hits.begin(), hits.end(), [](int h) { return h == 1; })) << what;
        }
    }
}

TEST(BrickLayout, MatchesE9AndKeepsEachBrickContiguous) {
    for (int c : {4, 8, 12}) {
        const std::array<int, 3> size{3 * c - 2, 2 * c + 1, c + 5};
        const BrickLayout layout = BrickLayout::make(size, c);
        const int bx = layout.padded_size[0] / c, by = layout.padded_size[1] / c;
        const int bz = layout.padded_size[2] / c;
        const std::uint32_t c3 = std::uint32_t(c * c * c);
        for (int kb = 0; kb < bz; ++kb)
            for (int jb = 0; jb < by; ++jb)
                for (int ib = 0; ib < bx; ++ib) {
                    // Brick (ib, jb, kb) occupies one run of C³ addresses, bricks in x-fastest
                    // order, voxels inside x-fastest.
                    const std::uint32_t base = std::uint32_t((kb * by + jb) * bx + ib) * c3;
                    for (int k = 0; k < c; ++k)
                        for (int j = 0; j < c; ++j)
                            for (int i = 0; i < c; ++i) {
                                const int x = ib * c + i, y = jb * c + j, z = kb * c + k;
                                const std::uint32_t expected = base + std::uint32_t((k * c + j) * c + i);
                                ASSERT_EQ(layout.address(x, y, z), expected) << "C " << c;
                                // E9 as METHOD writes it.
                                const int px = layout.padded_size[0], py = layout.padded_size[1];
                                const int e9 = (x / c) * c * c * c + x % c +
                                               (y / c) * (px / c) * c * c * c + (y % c) * c +
                                               (z / c) * (px / c) * (py / c) * c * c * c + (z % c) * c * c;
                                ASSERT_EQ(layout.address(x, y, z), std::uint32_t(e9));
                            }
                }
    }
}

TEST(BrickLayout, RejectsBadEdges) {
    EXPECT_THROW(BrickLayout::make({4, 4, 4}, 0), Error);
    EXPECT_THROW(BrickLayout::make({4, -1, 4}, 4), Error);
}

TEST(BrickLayout, BrickChannelRoundTripsEveryVoxel) {
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> value(1, 65535);  // never 0, so padding is recognisable
    const Volume v = makeVolume({13, 6, 9}, {1, 1, 1}, 2, [&](int, int, int, int) { return value(rng); },
                                SampleType::UInt16);
    for (int c : {4, 8}) {
        const BrickLayout layout = BrickLayout::make(v.size, c);
        for (int ch = 0; ch < 2; ++ch) {
            const std::vector<std::uint16_t> bricked = brickChannel(v, ch, layout);
            ASSERT_EQ(bricked.size(), layout.paddedVoxelCount());
            std::vector<bool> real(bricked.size(), false);
            for (int z = 0; z < v.size[2]; ++z)
                for (int y = 0; y < v.size[1]; ++y)
                    for (int x = 0; x < v.size[0]; ++x) {
                        const std::uint32_t addr = layout.address(x, y, z);
                        ASSERT_EQ(bricked[addr], v.at(ch, x, y, z));
                        real[addr] = true;
                    }
            for (std::size_t a = 0; a < bricked.size(); ++a)
                if (!real[a]) {
                    ASSERT_EQ(bricked[a], 0) << "padding at " << a;
                }
        }
        EXPECT_THROW(brickChannel(v, 2, layout), Error);
        EXPECT_THROW(brickChannel(v, 0, BrickLayout::make({13, 6, 8}, c)), Error);
    }
}

// ---------------------------------------------------------------------------------------
// Homogeneous cells.

TEST(HomogeneousCells, HandmadeVolume) {
    // 5×4×3 voxels: 4×3×2 = 24 cells.
    Volume v = makeVolume({5, 4, 3}, {1, 1, 1}, 2, [](int c, int, int, int) { return c == 0 ? 7 : 3; });
    const CellGrid grid{{4, 3, 2}};
    std::vector<std::uint32_t> flags = homogeneousCellFlags(v);
    ASSERT_EQ(flags.size(), 1u);
    EXPECT_EQ(flags[0], (1u << 24) - 1) << "all cells homogeneous, no bits past the last cell";

    // One voxel changed in channel 0: the 8 cells sharing it vary.
    v.channels[0].voxels[v.index(2, 1, 1)] = 8;
    flags = homogeneousCellFlags(v);
    for (int k = 0; k < 2; ++k)
        for (int j = 0; j < 3; ++j)
            for (int i = 0; i < 4; ++i) {
                const bool touches = (i == 1 || i == 2) && (j == 0 || j == 1);
                EXPECT_EQ(flag(flags, grid.index(i, j, k)), !touches) << i << " " << j << " " << k;
            }

    // Channel 1 varies at a corner voxel that channel 0 leaves uniform: that cell goes too.
    EXPECT_TRUE(flag(flags, grid.index(3, 2, 1)));
    v.channels[1].voxels[v.index(4, 3, 2)] = 4;
    flags = homogeneousCellFlags(v);
    EXPECT_FALSE(flag(flags, grid.index(3, 2, 1)));
    EXPECT_TRUE(flag(flags, grid.index(3, 2, 0)));
    EXPECT_TRUE(flag(flags, grid.index(0, 0, 0)));
}

TEST(HomogeneousCells, MatchBruteForceAcrossWords) {
    std::mt19937 rng(3);
    std::bernoulli_distribution bump(0.04);
    const Volume v = makeVolume({10, 6, 4}, {1, 1, 1}, 3,
                                [&](int c, int, int, int) { return 20 * c + (bump(rng) ? 1 : 0); });
    const CellGrid grid{{9, 5, 3}};
    const std::vector<std::uint32_t> flags = homogeneousCellFlags(v);
    ASSERT_EQ(flags.size(), (grid.count() + 31) / 32);
    int homogeneous = 0;
    for (int k = 0; k < 3; ++k)
        for (int j = 0; j < 5; ++j)
            for (int i = 0; i < 9; ++i) {
                bool equal = true;
                for (int c = 0; c < 3; ++c)
                    for (int n = 0; n < 8; ++n)
                        equal = equal && v.at(c, i + (n & 1), j + ((n >> 1) & 1), k + (n >> 2)) == v.at(c, i, j, k);
                EXPECT_EQ(flag(flags, grid.index(i, j, k)), equal) << i << " " << j << " " << k;
                homogeneous += equal ? 1 : 0;
            }
    EXPECT_GT(homogeneous, 0);
    EXPECT_LT(homogeneous, int(grid.count()));
    for (std::size_t c = grid.count(); c < flags.size() * 32; ++c) EXPECT_FALSE(flag(flags, c));
}

TEST(HomogeneousCells, DegenerateVolumeHasNoCells) {
    const Volume v = makeVolume({5, 1, 3}, {1, 1, 1}, 1, [](int, int, int, int) { return 1; });
    EXPECT_TRUE(homogeneousCellFlags(v).empty());
}

// ---------------------------------------------------------------------------------------
// Occupancy.

struct ChannelTable {
    float low, high;
    std::vector<float> entries;
};

RenderSetup makeSetup(const Volume& v, const std::vector<ChannelTable>& channels, int classification) {
    RenderSetup setup;
    for (int a = 0; a < 3; ++a) {
        setup.params.size[a] = v.size[a];
        setup.params.spacing_um[a] = float(v.spacing_um[a]);
    }
    setup.params.size[3] = int(channels.size());
    setup.params.classification = classification;
    for (std::size_t l = 0; l < channels.size(); ++l) {
        TzChannelParams& ch = setup.params.channels[l];
        ch.window_low = channels[l].low;
        ch.window_high = channels[l].high;
        ch.lut_offset = int(setup.tables.size());
        ch.lut_size = int(channels[l].entries.size());
        setup.tables.insert(setup.tables.end(), channels[l].entries.begin(), channels[l].entries.end());
    }
    return setup;
}

// 0 below entry `first`, 1 from it on.
std::vector<float> stepTable(int n, int first) {
    std::vector<float> t(std::size_t(n), 0.0f);
    for (int e = first; e < n; ++e) t[std::size_t(e)] = 1.0f;
    return t;
}

// 0 up to entry `last_zero`, then rising linearly to 0.8 at the end.
std::vector<float> rampTable(int n, int last_zero) {
    std::vector<float> t(std::size_t(n), 0.0f);
    for (int e = last_zero + 1; e < n; ++e) t[std::size_t(e)] = 0.8f * float(e - last_zero) / float(n - 1 - last_zero);
    return t;
}

// Non-zero only on entries [first, last].
std::vector<float> bandTable(int n, int first, int last) {
    std::vector<float> t(std::size_t(n), 0.0f);
    for (int e = first; e <= last; ++e) t[std::size_t(e)] = 0.5f;
    return t;
}

// What the reference caster can see: the classification at 5³ points of every cell, exactly
// as it computes it (E3 in float, tz_window, tz_lookup; pre-classification interpolates the
// vertices' opacities).
std::vector<std::uint8_t> bruteOccupancy(const Volume& v, const RenderSetup& setup) {
    const CellGrid grid{{v.size[0] - 1, v.size[1] - 1, v.size[2] - 1}};
    std::vector<std::uint8_t> occupied(grid.count(), 0);
    const int offsets[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1},
                               {1, 0, 1}, {0, 1, 1}, {1, 1, 0}, {1, 1, 1}};
    for (int k = 0; k < grid.cells[2]; ++k)
        for (int j = 0; j < grid.cells[1]; ++j)
            for (int i = 0; i < grid.cells[0]; ++i) {
                std::uint8_t mask = 0;
                for (int l = 0; l < setup.channel_count(); ++l) {
                    bool any = false;
                    const TzChannelParams& ch = setup.params.channels[l];
                    const float* table = setup.tables.data() + ch.lut_offset;
                    float values[8], alphas[8];
                    for (int n = 0; n < 8; ++n) {
                        values[n] = float(v.at(l, i + offsets[n][0], j + offsets[n][1], k + offsets[n][2]));
                        alphas[n] = tz_lookup(table, ch.lut_size, tz_window(values[n], ch.window_low, ch.window_high));
                    }
                    for (int s = 0; s < 125 && !any; ++s) {
                        const float x = float(s % 5) / 4, y = float((s / 5) % 5) / 4, z = float(s / 25) / 4;
                        const float alpha =
                            setup.params.classification == TZ_PRE_CLASSIFICATION
                                ? tz_trilinear(alphas, x, y, z)
                                : tz_lookup(table, ch.lut_size,
                                            tz_window(tz_trilinear(values, x, y, z), ch.window_low, ch.window_high));
                        any = alpha != 0.0f;
                    }
                    if (any) mask = std::uint8_t(mask | (1u << l));
                }
                occupied[grid.index(i, j, k)] = mask;
            }
    return occupied;
}

// A smooth field crossing the whole value range, plus a little noise: cells have narrow
// vertex ranges and lie on both sides of every threshold.
Volume smoothVolume(std::array<int, 3> size, int channels, int max_value, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> noise(-max_value / 50, max_value / 50);
    return makeVolume(size, {0.3, 0.5, 1.7}, channels,
                      [&](int c, int x, int y, int z) {
                          const double s = 0.5 + 0.5 * std::sin(0.45 * x + 0.3 * y + 1.1 * c) *
                                                     std::cos(0.35 * z - 0.2 * y);
                          return std::clamp(int(s * max_value) + noise(rng), 0, max_value);
                      },
                      max_value > 255 ? SampleType::UInt16 : SampleType::UInt8);
}

// Compares occupancy masks with brute force: every channel brute force finds is in the mask
// (a superset); equal when `tight`.
void checkOccupancy(const Volume& v, const RenderSetup& setup, bool tight, const std::string& what) {
    const std::vector<std::uint8_t> occupied = occupiedCells(v, setup);
    const std::vector<std::uint8_t> brute = bruteOccupancy(v, setup);
    ASSERT_EQ(occupied.size(), brute.size()) << what;
    int occupied_count = 0, brute_count = 0, mismatches = 0;
    for (std::size_t c = 0; c < brute.size(); ++c) {
        ASSERT_EQ(occupied[c] & brute[c], brute[c]) << what << ": cell " << c << " can classify non-zero in a channel "
                                                    << "its mask leaves out";
        if (tight && occupied[c] != brute[c]) ++mismatches;
        occupied_count += occupied[c] != 0;
        brute_count += brute[c] != 0;
    }
    EXPECT_EQ(mismatches, 0) << what;
    // The volumes are made to have both empty and occupied cells.
    EXPECT_GT(brute_count, 0) << what;
    EXPECT_LT(occupied_count, int(brute.size())) << what;
}

TEST(OccupiedCells, EightBitMatchesBruteForce) {
    // Window [0.5, 255.5] over 256 entries: every integer value sits half-way between two
    // entries (f = v − 0.5), where the conservative range is exactly what vertices reach.
    for (unsigned seed : {1u, 2u, 3u}) {
        const Volume v = smoothVolume({11, 9, 7}, 1, 255, seed);
        for (int cls : {TZ_POST_CLASSIFICATION, TZ_PRE_CLASSIFICATION}) {
            const std::string what = "seed " + std::to_string(seed) + (cls ? " pre" : " post");
            checkOccupancy(v, makeSetup(v, {{0.5f, 255.5f, stepTable(256, 140)}}, cls), true, what + " step");
            checkOccupancy(v, makeSetup(v, {{0.5f, 255.5f, rampTable(256, 90)}}, cls), true, what + " ramp");
            // Conservative only: a band between entries may fall between what samples reach.
            checkOccupancy(v, makeSetup(v, {{0.5f, 255.5f, bandTable(256, 100, 104)}}, cls), false,
                           what + " band");
            // A window that does not line up with the entries.
            checkOccupancy(v, makeSetup(v, {{37.3f, 201.9f, rampTable(256, 120)}}, cls), false,
                           what + " off-grid ramp");
        }
    }
}

TEST(OccupiedCells, SixteenBitMatchesBruteForce) {
    // 4096 entries; window of 16 values per entry, offset by half a value: f never integer.
    const Volume v = smoothVolume({9, 8, 6}, 1, 65535, 11);
    const float low = 7.5f, high = low + 16.0f * 4095.0f;
    for (int cls : {TZ_POST_CLASSIFICATION, TZ_PRE_CLASSIFICATION}) {
        checkOccupancy(v, makeSetup(v, {{low, high, stepTable(4096, 2500)}}, cls), true, "step");
        checkOccupancy(v, makeSetup(v, {{low, high, rampTable(4096, 1500)}}, cls), true, "ramp");
        checkOccupancy(v, makeSetup(v, {{low, high, bandTable(4096, 2000, 2003)}}, cls), false, "band");
        checkOccupancy(v, makeSetup(v, {{1000.0f, 30000.0f, rampTable(4096, 3000)}}, cls), false, "off-grid");
    }
}

TEST(OccupiedCells, AnyChannelOccupies) {
    const Volume v = smoothVolume({10, 8, 6}, 2, 255, 5);
    const std::vector<float> transparent(256, 0.0f);
    const RenderSetup both =
        makeSetup(v, {{0.5f, 255.5f, stepTable(256, 200)}, {0.5f, 255.5f, stepTable(256, 180)}}, 0);
    checkOccupancy(v, both, true, "two channels");
    const RenderSetup first = makeSetup(v, {{0.5f, 255.5f, stepTable(256, 200)}, {0.5f, 255.5f, transparent}}, 0);
    const RenderSetup second = makeSetup(v, {{0.5f, 255.5f, transparent}, {0.5f, 255.5f, stepTable(256, 180)}}, 0);
    const auto o_both = occupiedCells(v, both), o_first = occupiedCells(v, first);
    const auto o_second = occupiedCells(v, second);
    for (std::size_t c = 0; c < o_both.size(); ++c) {
        EXPECT_EQ(o_both[c], o_first[c] | o_second[c]);
        EXPECT_TRUE(o_first[c] == 0 || o_first[c] == 1) << "channel 0 is bit 0";
        EXPECT_TRUE(o_second[c] == 0 || o_second[c] == 2) << "channel 1 is bit 1";
    }
    EXPECT_NE(o_first, o_second);

    const auto none = occupiedCells(v, makeSetup(v, {{0, 255, transparent}, {0, 255, transparent}}, 0));
    EXPECT_TRUE(std::all_of(none.begin(), none.end(), [](std::uint8_t o) { return o == 0; }));
}

TEST(OccupiedCells, DegenerateWindow) {
    // low == high: tz_window reads 0 at or below it, 1 above. (Vertices exactly at the window
    // would count as occupied: E3 in float may land a hair above them.)
    const Volume v = makeVolume({3, 2, 2}, {1, 1, 1}, 1, [](int, int x, int, int) { return x == 2 ? 60 : 40; });
    std::vector<float> last_only(256, 0.0f);
    last_only.back() = 1.0f;
    const auto occupied = occupiedCells(v, makeSetup(v, {{50.0f, 50.0f, last_only}}, 0));
    ASSERT_EQ(occupied.size(), 2u);
    EXPECT_EQ(occupied[0], 0);
    EXPECT_EQ(occupied[1], 1);
    checkOccupancy(v, makeSetup(v, {{50.0f, 50.0f, last_only}}, 0), true, "degenerate window");
}

TEST(OccupiedCells, RejectsInconsistentSetups) {
    const Volume v = smoothVolume({4, 4, 4}, 1, 255, 1);
    RenderSetup setup = makeSetup(v, {{0, 255, stepTable(256, 3)}}, 0);
    setup.params.size[3] = 2;
    EXPECT_THROW(occupiedCells(v, setup), Error);
    setup.params.size[3] = 1;
    setup.params.channels[0].lut_offset = 10;
    EXPECT_THROW(occupiedCells(v, setup), Error);
}

// Level 0 as the OpenCL renderer holds it once the loaded copy is given back: bricked, channels
// interleaved or in planes, bytes or 16-bit samples.
struct BrickedCopy {
    BrickLayout layout;
    std::vector<std::uint8_t> bytes;
    std::vector<std::uint16_t> words;
    std::size_t voxel_stride = 1, channel_stride = 0;
    VoxelRows rows(const Volume& shape) const {
        const void* samples = shape.sample_type == SampleType::UInt8 ? static_cast<const void*>(bytes.data())
                                                                     : static_cast<const void*>(words.data());
        return VoxelRows(shape, layout, samples, voxel_stride, channel_stride);
    }
};

BrickedCopy brickedCopy(const Volume& v, int edge, bool interleave) {
    BrickedCopy b;
    b.layout = BrickLayout::make(v.size, edge);
    const std::size_t channels = v.channels.size(), padded = b.layout.paddedVoxelCount();
    b.voxel_stride = interleave ? channels : 1;
    b.channel_stride = interleave ? 1 : padded;
    // Padding voxels 0, as the renderer's are (VoxelRows::maxValue reads them).
    if (v.sample_type == SampleType::UInt8) b.bytes.assign(padded * channels, 0);
    else b.words.assign(padded * channels, 0);
    for (std::size_t l = 0; l < channels; ++l)
        for (int z = 0; z < v.size[2]; ++z)
            for (int y = 0; y < v.size[1]; ++y) {
                if (v.sample_type == SampleType::UInt8)
                    brickRow(v, int(l), b.layout, y, z, b.bytes.data() + l * b.channel_stride, b.voxel_stride);
                else
                    brickRow(v, int(l), b.layout, y, z, b.words.data() + l * b.channel_stride, b.voxel_stride);
            }
    return b;
}

TEST(VoxelRows, FromBricksGiveTheVolumesRowsMaximaFlagsAndOccupancy) {
    for (const bool sixteen : {false, true})
        for (const bool interleave : {true, false})
            for (const int edge : {4, 8}) {
                const int max_value = sixteen ? 65535 : 255;
                const Volume v = smoothVolume({13, 10, 9}, 3, max_value, 7);
                // The voxel vectors of `shape` are empty: everything must come from the bricks.
                Volume shape = v;
                for (Channel& c : shape.channels) c.voxels.clear();
                const BrickedCopy bricked = brickedCopy(v, edge, interleave);
                const VoxelRows rows = bricked.rows(shape);
                const std::string what = std::string(sixteen ? "uint16" : "uint8") +
                                         (interleave ? " interleaved" : " planes") + " edge " + std::to_string(edge);
                std::vector<std::uint16_t> scratch(std::size_t(v.size[0]));
                for (int l = 0; l < 3; ++l) {
                    for (int z = 0; z < v.size[2]; ++z)
                        for (int y = 0; y < v.size[1]; ++y) {
                            const std::uint16_t* row = rows.row(l, y, z, scratch.data());
                            for (int x = 0; x < v.size[0]; ++x)
                                ASSERT_EQ(row[x], v.at(l, x, y, z)) << what << " channel " << l << " at " << x << ","
                                                                    << y << "," << z;
                        }
                    EXPECT_EQ(rows.maxValue(l), VoxelRows(v).maxValue(l)) << what;
                    EXPECT_EQ(rows.maxValue(l), *std::max_element(v.channels[std::size_t(l)].voxels.begin(),
                                                                  v.channels[std::size_t(l)].voxels.end()))
                        << what;
                }
                EXPECT_EQ(homogeneousCellFlags(rows), homogeneousCellFlags(v)) << what;
                const float high = float(max_value) + 0.5f;
                const int n = sixteen ? 4096 : 256;
                const RenderSetup setup = makeSetup(
                    v, {{0.5f, high, rampTable(n, n / 3)}, {0.5f, high, stepTable(n, n / 2)}, {0.5f, high, bandTable(n, n / 4, n / 4 + 3)}},
                    TZ_POST_CLASSIFICATION);
                const auto from_bricks = occupiedCells(rows, setup), from_volume = occupiedCells(v, setup);
                EXPECT_EQ(from_bricks, from_volume) << what;
                // Not a trivial mask: some cells hold some channels, others none.
                EXPECT_GT(std::count(from_volume.begin(), from_volume.end(), std::uint8_t(0)), 0) << what;
                EXPECT_GT(std::count(from_volume.begin(), from_volume.end(), std::uint8_t(7)), 0) << what;
            }
}

TEST(VoxelRows, RejectsALayoutOfAnotherSize) {
    const Volume v = smoothVolume({6, 5, 4}, 1, 255, 1);
    const BrickLayout other = BrickLayout::make({6, 5, 5}, 4);
    const std::vector<std::uint8_t> samples(other.paddedVoxelCount(), 0);
    EXPECT_THROW(VoxelRows(v, other, samples.data(), 1, 0), Error);
}

// ---------------------------------------------------------------------------------------
// Distance field.

// floor(d / unit) clamped to 255, d the smallest box-to-box distance to an occupied cell.
std::vector<double> bruteDistances(const std::vector<std::uint8_t>& occupied, const CellGrid& g,
                                   const std::array<double, 3>& s) {
    std::vector<double> d(g.count(), std::numeric_limits<double>::infinity());
    for (int k = 0; k < g.cells[2]; ++k)
        for (int j = 0; j < g.cells[1]; ++j)
            for (int i = 0; i < g.cells[0]; ++i)
                for (int kb = 0; kb < g.cells[2]; ++kb)
                    for (int jb = 0; jb < g.cells[1]; ++jb)
                        for (int ib = 0; ib < g.cells[0]; ++ib) {
                            if (!occupied[g.index(ib, jb, kb)]) continue;
                            const double gx = std::max(0, std::abs(i - ib) - 1) * s[0];
                            const double gy = std::max(0, std::abs(j - jb) - 1) * s[1];
                            const double gz = std::max(0, std::abs(k - kb) - 1) * s[2];
                            double& dc = d[g.index(i, j, k)];
                            dc = std::min(dc, std::sqrt(gx * gx + gy * gy + gz * gz));
                        }
    return d;
}

// Exact byte equality, except where d/unit lies within 1e-9 of an integer: there floor may
// go either way with rounding.
void expectField(const std::vector<std::uint8_t>& field, const std::vector<double>& brute, double unit,
                 const std::string& what) {
    ASSERT_EQ(field.size(), brute.size()) << what;
    for (std::size_t c = 0; c < brute.size(); ++c) {
        const double units = brute[c] / unit;
        const double expected = std::min(255.0, std::floor(units));
        if (field[c] == expected) continue;
        const bool boundary = std::fabs(units - std::round(units)) < 1e-9 &&
                              std::fabs(double(field[c]) - expected) <= 1.0;
        EXPECT_TRUE(boundary) << what << ": cell " << c << " has " << int(field[c]) << ", brute force "
                              << expected << " (d/unit " << units << ")";
    }
}

TEST(DistanceField, MatchesBruteForceOnRandomVolumes) {
    const std::array<double, 3> spacing{0.3, 0.5, 1.7};
    const CellGrid grid{{9, 7, 5}};
    int checked = 0;
    for (unsigned seed : {1u, 2u, 3u, 4u, 5u}) {
        for (double density : {0.005, 0.02, 0.08, 0.3}) {
            std::mt19937 rng(seed);
            std::bernoulli_distribution occupied_p(density);
            std::vector<std::uint8_t> occupied(grid.count());
            for (auto& o : occupied) o = occupied_p(rng) ? 1 : 0;
            if (std::find(occupied.begin(), occupied.end(), 1) == occupied.end()) occupied[seed * 17] = 1;
            const std::vector<double> brute = bruteDistances(occupied, grid, spacing);
            for (double unit : {0.3, 0.02, 1.0}) {
                const std::string what = "seed " + std::to_string(seed) + " density " + std::to_string(density) +
                                         " unit " + std::to_string(unit);
                expectField(distanceField(occupied, grid, spacing, unit), brute, unit, what);
                ++checked;
            }
        }
    }
    EXPECT_EQ(checked, 60);
}

TEST(DistanceField, MatchesBruteForceOnLongerLines) {
    // Rows longer than the transform's blocks of gathered lines, and uneven block tails.
    const std::array<double, 3> spacing{0.2, 0.2, 0.6};
    const CellGrid grid{{37, 19, 11}};
    std::mt19937 rng(9);
    std::bernoulli_distribution occupied_p(0.004);
    std::vector<std::uint8_t> occupied(grid.count());
    for (auto& o : occupied) o = occupied_p(rng) ? 1 : 0;
    expectField(distanceField(occupied, grid, spacing, 0.2), bruteDistances(occupied, grid, spacing), 0.2,
                "37x19x11");
}

// Occupancy patterns with the symmetries random grids lack (equidistant sites, whole planes
// and lines, sites on the borders), on a grid whose rows are longer than the transform's
// blocks of 8 lines and end in an uneven block.
std::vector<std::pair<std::string, std::vector<std::uint8_t>>> structuredOccupancies(const CellGrid& g) {
    const auto make = [&](const std::function<bool(int, int, int)>& occupied) {
        std::vector<std::uint8_t> cells(g.count(), 0);
        for (int k = 0; k < g.cells[2]; ++k)
            for (int j = 0; j < g.cells[1]; ++j)
                for (int i = 0; i < g.cells[0]; ++i) cells[g.index(i, j, k)] = occupied(i, j, k) ? 1 : 0;
        return cells;
    };
    const int nx = g.cells[0], ny = g.cells[1], nz = g.cells[2];
    return {
        {"one corner", make([](int i, int j, int k) { return i == 0 && j == 0 && k == 0; })},
        {"two opposite corners",
         make([&](int i, int j, int k) { return (i == 0 && j == 0 && k == 0) || (i == nx - 1 && j == ny - 1 && k == nz - 1); })},
        {"a plane across x", make([&](int i, int, int) { return i == nx / 2; })},
        {"a line along z", make([&](int i, int j, int) { return i == 3 && j == ny - 2; })},
        {"a line along x", make([&](int, int j, int k) { return j == 1 && k == nz / 2; })},
        {"a lattice every 6, 5, 3 cells", make([](int i, int j, int k) { return i % 6 == 1 && j % 5 == 2 && k % 3 == 0; })},
        {"a hollow box", make([&](int i, int j, int k) {
             const bool inside = i >= 2 && i <= nx - 3 && j >= 2 && j <= ny - 3 && k >= 1 && k <= nz - 2;
             const bool border = i == 2 || i == nx - 3 || j == 2 || j == ny - 3 || k == 1 || k == nz - 2;
             return inside && border;
         })},
        {"a sphere's shell", make([&](int i, int j, int k) {
             const double r2 = (i - nx / 2.0) * (i - nx / 2.0) + (j - ny / 2.0) * (j - ny / 2.0) +
                               4.0 * (k - nz / 2.0) * (k - nz / 2.0);
             return r2 >= 16 && r2 < 25;
         })},
        {"a channel mask (non-zero bytes other than 1)",
         make([](int i, int j, int k) { return (i + 2 * j + 3 * k) % 29 == 0; })},
    };
}

TEST(DistanceField, MatchesBruteForceOnStructuredGrids) {
    const CellGrid grid{{21, 13, 7}};
    // Isotropic, the 0.2 × 0.2 × 0.5 µm, and anisotropic along every axis.
    const std::vector<std::pair<std::array<double, 3>, double>> spacings_units{
        {{0.2, 0.2, 0.2}, 0.2}, {{0.2, 0.2, 0.5}, 0.2}, {{0.3, 0.5, 1.7}, 0.3}, {{1.3, 0.4, 0.4}, 0.4}, {{0.2, 0.2, 0.5}, 0.07}};
    int checked = 0;
    for (auto [name, occupied] : structuredOccupancies(grid)) {
        if (name.rfind("a channel mask", 0) == 0)
            for (std::size_t c = 0; c < occupied.size(); ++c) occupied[c] = occupied[c] ? std::uint8_t(1u << (c % 3)) : 0;
        for (const auto& [spacing, unit] : spacings_units) {
            const std::string what = name + ", spacing " + std::to_string(spacing[0]) + " " + std::to_string(spacing[1]) +
                                     " " + std::to_string(spacing[2]) + ", unit " + std::to_string(unit);
            expectField(distanceField(occupied, grid, spacing, unit), bruteDistances(occupied, grid, spacing), unit, what);
            ++checked;
        }
    }
    EXPECT_EQ(checked, 45);
}

TEST(DistanceField, IsExactOnIntegerSpacings) {
    // With whole-number spacings and unit every squared distance is an integer, held exactly,
    // so the field must equal floor(sqrt(n) / unit) everywhere, boundaries included (the
    // brute force here is in integers: no tolerance at all).
    const CellGrid grid{{19, 11, 9}};
    for (const auto& [spacing, unit] : std::vector<std::pair<std::array<int, 3>, int>>{
             {{1, 1, 1}, 1}, {{1, 1, 2}, 1}, {{3, 1, 2}, 1}, {{2, 2, 5}, 2}}) {
        for (const auto& [name, occupied] : structuredOccupancies(grid)) {
            const auto field = distanceField(occupied, grid, {double(spacing[0]), double(spacing[1]), double(spacing[2])},
                                             double(unit));
            ASSERT_EQ(field.size(), grid.count());
            for (int k = 0; k < grid.cells[2]; ++k)
                for (int j = 0; j < grid.cells[1]; ++j)
                    for (int i = 0; i < grid.cells[0]; ++i) {
                        long long best = std::numeric_limits<long long>::max();
                        for (int kb = 0; kb < grid.cells[2]; ++kb)
                            for (int jb = 0; jb < grid.cells[1]; ++jb)
                                for (int ib = 0; ib < grid.cells[0]; ++ib) {
                                    if (!occupied[grid.index(ib, jb, kb)]) continue;
                                    const long long gx = std::max(0, std::abs(i - ib) - 1) * spacing[0];
                                    const long long gy = std::max(0, std::abs(j - jb) - 1) * spacing[1];
                                    const long long gz = std::max(0, std::abs(k - kb) - 1) * spacing[2];
                                    best = std::min(best, gx * gx + gy * gy + gz * gz);
                                }
                        long long root = 0;  // floor(sqrt(best))
                        while ((root + 1) * (root + 1) <= best) ++root;
                        const long long expected = std::min<long long>(255, root / unit);
                        ASSERT_EQ(field[grid.index(i, j, k)], expected)
                            << name << ", spacing " << spacing[0] << " " << spacing[1] << " " << spacing[2] << ", unit "
                            << unit << ", cell " << i << " " << j << " " << k << " (squared distance " << best << ")";
                    }
        }
    }
}

TEST(DistanceField, MatchesBruteForceOnEveryLevelOfTheLodPyramid) {
    // What the renderer builds per level (host/opencl/opencl_renderer.cpp classify()): the
    // level's occupancy under the classification, its own spacing, the unit its finest spacing.
    // 0.2 × 0.2 × 0.5 µm: levels 1 and 2 keep z, level 3 halves it, so the levels' spacings
    // change from anisotropic to isotropic and back.
    const Volume v = makeVolume({44, 34, 12}, {0.2, 0.2, 0.5}, 2, [](int c, int x, int y, int z) {
        const double blob = std::exp(-((x - 14.0 - 12 * c) * (x - 14.0 - 12 * c) + (y - 17.0) * (y - 17.0)) / 18.0 -
                                     (z - 6.0) * (z - 6.0) / 4.0);
        return int(200 * blob) + ((x * 7 + y * 3 + z + c) % 5);
    });
    const RenderSetup setup = makeSetup(v, {{0, 255, stepTable(256, 40)}, {0, 255, rampTable(256, 90)}}, 0);
    for (const auto& reductions : {std::vector<LodReduction>{LodReduction::Average, LodReduction::Average},
                                   std::vector<LodReduction>{LodReduction::Max, LodReduction::Average}}) {
        const LodPyramid pyramid(v, 4, reductions);
        ASSERT_EQ(pyramid.levels(), 4);
        for (int l = 0; l < pyramid.levels(); ++l) {
            const Volume& level = pyramid.level(l);
            const CellGrid grid{{level.size[0] - 1, level.size[1] - 1, level.size[2] - 1}};
            const std::vector<std::uint8_t> occupied = occupiedCells(level, setup);
            const std::size_t count = std::size_t(std::count_if(occupied.begin(), occupied.end(), [](auto o) { return o != 0; }));
            ASSERT_GT(count, 0u) << "level " << l;
            ASSERT_LT(count, occupied.size()) << "level " << l;
            const double unit = std::min({level.spacing_um[0], level.spacing_um[1], level.spacing_um[2]});
            expectField(distanceField(occupied, grid, level.spacing_um, unit), bruteDistances(occupied, grid, level.spacing_um),
                        unit, "level " + std::to_string(l) + (reductions[0] == LodReduction::Max ? ", max" : ", average"));
        }
    }
}

TEST(DistanceField, NoOccupiedCellIsFarEverywhere) {
    const CellGrid grid{{6, 5, 4}};
    const auto field = distanceField(std::vector<std::uint8_t>(grid.count(), 0), grid, {0.3, 0.5, 1.7}, 0.3);
    ASSERT_EQ(field.size(), grid.count());
    EXPECT_TRUE(std::all_of(field.begin(), field.end(), [](std::uint8_t d) { return d == 255; }));
}

TEST(DistanceField, SingleOccupiedCell) {
    const CellGrid grid{{7, 7, 7}};
    const std::array<double, 3> spacing{0.3, 0.5, 1.7};
    std::vector<std::uint8_t> occupied(grid.count(), 0);
    occupied[grid.index(3, 3, 3)] = 1;
    const auto field = distanceField(occupied, grid, spacing, 0.3);
    for (int k = 0; k < 7; ++k)
        for (int j = 0; j < 7; ++j)
            for (int i = 0; i < 7; ++i) {
                const bool neighbour = std::abs(i - 3) <= 1 && std::abs(j - 3) <= 1 && std::abs(k - 3) <= 1;
                if (neighbour)
                    EXPECT_EQ(field[grid.index(i, j, k)], 0) << i << " " << j << " " << k;
                else
                    EXPECT_GT(field[grid.index(i, j, k)], 0) << i << " " << j << " " << k;
            }
    // Two cells along z: one empty cell (1.7 µm) between the boxes: 1.7 / 0.3 = 5.67.
    EXPECT_EQ(field[grid.index(3, 3, 5)], 5);
    // The far corner: gaps of 2 cells per axis.
    EXPECT_EQ(field[grid.index(6, 6, 6)], int(std::floor(std::sqrt(0.36 + 1.0 + 11.56) / 0.3)));
}

// Clears the cells [lo, hi) of an occupancy grid.
void emptyBox(std::vector<std::uint8_t>& occupied, const CellGrid& grid, std::array<int, 3> lo, std::array<int, 3> hi) {
    for (int k = lo[2]; k < hi[2]; ++k)
        for (int j = lo[1]; j < hi[1]; ++j)
            for (int i = lo[0]; i < hi[0]; ++i) occupied[grid.index(i, j, k)] = 0;
}

// Dense occupancy (a stack whose fog fills it): almost every cell within one cell of an occupied
// one. The few others are computed one by one; the field must be the separable transform's,
// byte for byte, and the brute force's.
TEST(DistanceField, DenseOccupancyGivesTheSeparableTransformsField) {
    const CellGrid grid{{40, 32, 16}};
    std::vector<std::uint8_t> occupied(grid.count(), 1);
    // A hole of 5³ empty cells (27 cells outside the dilated set), and a 3×3 tunnel through the
    // whole of x (its middle row has no site at all: 40 cells outside).
    emptyBox(occupied, grid, {3, 4, 2}, {8, 9, 7});
    emptyBox(occupied, grid, {0, 20, 9}, {40, 23, 12});
    const std::array<double, 3> spacing{0.2, 0.3, 0.9};
    const std::vector<double> brute = bruteDistances(occupied, grid, spacing);
    const int outside = int(std::count_if(brute.begin(), brute.end(), [](double d) { return d > 0; }));
    ASSERT_EQ(outside, 27 + 40);
    ASSERT_LE(outside, int(grid.count() / 256)) << "dense enough for the one-by-one path";
    for (double unit : {0.2, 0.05, 0.001}) {  // 0.001: most outside cells clamp at 255
        const auto fastest = distanceField(occupied, grid, spacing, unit);
        EXPECT_EQ(fastest, distanceField(occupied, grid, spacing, unit, DistanceMethod::Separable)) << unit;
        expectField(fastest, brute, unit, "dense, unit " + std::to_string(unit));
    }
}

// Dense, but 1156 cells far from every site along y and z (x spacing 100× y's and z's): their
// searches together would read more rows than a quarter of the grid's cells, so the separable
// passes run instead, with the same field.
TEST(DistanceField, ADenseGridWithAFarCellFallsBackToTheSeparablePasses) {
    const CellGrid grid{{100, 60, 60}};
    std::vector<std::uint8_t> occupied(grid.count(), 1);
    emptyBox(occupied, grid, {40, 10, 10}, {43, 46, 46});
    const std::array<double, 3> spacing{1.0, 0.01, 0.01};
    const auto fastest = distanceField(occupied, grid, spacing, 0.01);
    EXPECT_EQ(fastest, distanceField(occupied, grid, spacing, 0.01, DistanceMethod::Separable));
    // The hole's middle cell: 1 µm from the dilated set along x, 0.17 µm (17 rows) along y and z.
    EXPECT_EQ(fastest[grid.index(41, 27, 27)], 17);
    EXPECT_EQ(fastest[grid.index(20, 27, 27)], 0);
}

TEST(DistanceField, ClampsAt255) {
    const CellGrid grid{{300, 1, 1}};
    std::vector<std::uint8_t> occupied(grid.count(), 0);
    occupied[0] = 1;
    const auto field = distanceField(occupied, grid, {1, 1, 1}, 1);
    EXPECT_EQ(field[0], 0);
    EXPECT_EQ(field[1], 0);
    EXPECT_EQ(field[2], 1);
    EXPECT_EQ(field[100], 99);
    EXPECT_EQ(field[256], 255);
    EXPECT_EQ(field[299], 255);
}

TEST(DistanceField, RejectsBadArguments) {
    const CellGrid grid{{3, 3, 3}};
    EXPECT_THROW(distanceField(std::vector<std::uint8_t>(5, 0), grid, {1, 1, 1}, 1), Error);
    EXPECT_THROW(distanceField(std::vector<std::uint8_t>(27, 0), grid, {1, 1, 1}, 0), Error);
    EXPECT_THROW(distanceField(std::vector<std::uint8_t>(27, 0), grid, {1, 0, 1}, 1), Error);
}

TEST(Acceleration, OccupancyFeedsTheDistanceField) {
    // End to end on a volume: occupancy from a classification, then the field from it.
    const Volume v = smoothVolume({12, 10, 8}, 1, 255, 4);
    const RenderSetup setup = makeSetup(v, {{0.5f, 255.5f, stepTable(256, 200)}}, 0);
    const std::vector<std::uint8_t> occupied = occupiedCells(v, setup);
    const CellGrid grid{{11, 9, 7}};
    const auto field = distanceField(occupied, grid, v.spacing_um, 0.3);
    expectField(field, bruteDistances(occupied, grid, v.spacing_um), 0.3, "volume");
    for (std::size_t c = 0; c < occupied.size(); ++c)
        if (occupied[c]) {
            EXPECT_EQ(field[c], 0);
        }
}

}  // namespace

// ---------------------------------------------------------------------------------------
// The brick cache's encodings: per-brick value ranges and channel masks.

TEST(BrickRanges, AreTheRangesOfTheBricksCellsVertices) {
    // Odd sizes: the last bricks along each axis are partial.
    const Volume v = smoothVolume({37, 21, 11}, 2, 4000, 5);
    for (int edge : {4, 5, 16}) {
        const BrickRanges r = brickRanges(v, edge);
        const CellBricks& b = r.bricks;
        ASSERT_EQ(b.bricks, (std::array<int, 3>{(36 + edge - 1) / edge, (20 + edge - 1) / edge, (10 + edge - 1) / edge}));
        ASSERT_EQ(r.min.size(), b.count() * 2);
        for (int bz = 0; bz < b.bricks[2]; ++bz)
            for (int by = 0; by < b.bricks[1]; ++by)
                for (int bx = 0; bx < b.bricks[0]; ++bx)
                    for (int l = 0; l < 2; ++l) {
                        // Brick (bx, by, bz)'s cells have vertices bx·edge .. bx·edge + edge, clipped.
                        std::uint16_t mn = 65535, mx = 0;
                        for (int z = bz * edge; z <= std::min(bz * edge + edge, 10); ++z)
                            for (int y = by * edge; y <= std::min(by * edge + edge, 20); ++y)
                                for (int x = bx * edge; x <= std::min(bx * edge + edge, 36); ++x) {
                                    mn = std::min(mn, v.at(l, x, y, z));
                                    mx = std::max(mx, v.at(l, x, y, z));
                                }
                        const std::size_t e = b.index(bx, by, bz) * 2 + std::size_t(l);
                        ASSERT_EQ(r.min[e], mn) << edge << " brick " << bx << "," << by << "," << bz << " channel " << l;
                        ASSERT_EQ(r.max[e], mx) << edge << " brick " << bx << "," << by << "," << bz << " channel " << l;
                    }
    }
}

TEST(OccupiedBricks, HoldEveryChannelOfTheirCellsAndAreEmptyWhereTheCellsAre) {
    const Volume v = smoothVolume({37, 21, 11}, 2, 4000, 6);
    const float low = 7.5f, high = low + 4095.0f;
    const RenderSetup setup = makeSetup(v, {{low, high, stepTable(4096, 3600)}, {low, high, bandTable(4096, 100, 300)}},
                                        TZ_POST_CLASSIFICATION);
    const auto cells = occupiedCells(v, setup);
    const CellGrid grid{{36, 20, 10}};
    const int edge = 5;
    const BrickRanges ranges = brickRanges(v, edge);
    const auto bricks = occupiedBricks(v, ranges, setup);
    ASSERT_EQ(bricks.size(), ranges.bricks.count());
    int empty = 0, full = 0;
    for (std::size_t brick = 0; brick < bricks.size(); ++brick) {
        empty += bricks[brick] == 0;
        full += bricks[brick] == 3;
    }
    for (int k = 0; k < 10; ++k)
        for (int j = 0; j < 20; ++j)
            for (int i = 0; i < 36; ++i) {
                const std::uint8_t brick = bricks[ranges.bricks.index(i / edge, j / edge, k / edge)];
                ASSERT_EQ(brick & cells[grid.index(i, j, k)], cells[grid.index(i, j, k)])
                    << "cell " << i << "," << j << "," << k << " shows a channel its brick leaves out";
            }
    // The volume has both: bricks to skip and bricks with both channels.
    EXPECT_GT(empty, 0);
    EXPECT_GT(full, 0);
    // Transparent everywhere: no brick shows anything.
    const RenderSetup none = makeSetup(v, {{low, high, std::vector<float>(4096, 0.0f)}, {low, high, std::vector<float>(4096, 0.0f)}},
                                       TZ_POST_CLASSIFICATION);
    for (std::uint8_t m : occupiedBricks(v, ranges, none)) ASSERT_EQ(m, 0);
    // Ranges of another volume are refused.
    const Volume other = smoothVolume({20, 21, 11}, 2, 4000, 6);
    EXPECT_THROW(occupiedBricks(other, ranges, makeSetup(other, {{low, high, stepTable(4096, 3600)}, {low, high, stepTable(4096, 3600)}}, TZ_POST_CLASSIFICATION)), Error);
}
