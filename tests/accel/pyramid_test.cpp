// The level-of-detail pyramid (host/accel/pyramid.h): level geometry and the two reductions.
#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <memory>
#include <string>

#include <fmt/format.h>

#include "host/accel/pyramid.h"
#include "host/error.h"
#include "host/scene/scene.h"
#include "tests/support/test_volumes.h"

namespace tinviz {
namespace {

Volume pointVolume(std::array<int, 3> size, std::array<double, 3> spacing, std::uint16_t background,
                   std::array<int, 3> point, std::uint16_t peak) {
    Volume v;
    v.size = size;
    v.spacing_um = spacing;
    v.sample_type = SampleType::UInt16;
    Channel c;
    c.name = "c0";
    c.voxels.assign(v.voxelCount(), background);
    c.voxels[v.index(point[0], point[1], point[2])] = peak;
    v.channels.push_back(c);
    return v;
}

TEST(LodPyramid, LevelsHalveXAndYAndZOnlyWhereItIsNotCoarser) {
    // The 1024²×100 stack at 0.2 × 0.2 × 0.5 µm: z is coarser until x passes it.
    std::array<int, 3> size{1024, 1024, 100};
    std::array<double, 3> spacing{0.2, 0.2, 0.5};
    const std::array<int, 3> sizes[] = {{513, 513, 100}, {257, 257, 100}, {129, 129, 51}, {65, 65, 26}};
    const std::array<double, 3> spacings[] = {{0.4, 0.4, 0.5}, {0.8, 0.8, 0.5}, {1.6, 1.6, 1.0}, {3.2, 3.2, 2.0}};
    for (int l = 0; l < 4; ++l) {
        const auto next_spacing = coarserSpacing(size, spacing);
        size = coarserSize(size, spacing);
        spacing = next_spacing;
        EXPECT_EQ(size, sizes[l]) << "level " << l + 1;
        for (int a = 0; a < 3; ++a) EXPECT_DOUBLE_EQ(spacing[a], spacings[l][a]) << "level " << l + 1 << " axis " << a;
    }
    EXPECT_EQ(lodLevelCount({1024, 1024, 100}), TZ_MAX_LOD_LEVELS);
    EXPECT_EQ(lodLevelCount({37, 29, 17}), 4);  // 19×15, 10×8, 6×5; then 4×3 would be too small
    EXPECT_EQ(lodLevelCount({5, 5, 5}), 1);
}

TEST(LodPyramid, EveryLevelCoversTheVolumesBox) {
    for (const std::array<int, 3>& size : {std::array<int, 3>{100, 101, 40}, {37, 29, 17}}) {
        const Volume v = pointVolume(size, {0.3, 0.3, 0.9}, 7, {0, 0, 0}, 7);
        const LodPyramid pyramid(v, 4, {LodReduction::Average});
        ASSERT_EQ(pyramid.levels(), 4);
        for (int l = 1; l < pyramid.levels(); ++l)
            for (int a = 0; a < 3; ++a)
                EXPECT_GE(pyramid.level(l).extentUm()[a], v.extentUm()[a] - 1e-9) << "level " << l << " axis " << a;
    }
}

TEST(LodPyramid, AveragingIsTheTentAndKeepsAConstant) {
    // A point of 1600 over 100 in the middle: the tent weighs its centre 1/2 per axis, so the
    // coarse voxel on it gets 100 + 1500 / 8 = 287.5, rounded to 288 (x, y and z halved: the
    // spacing is 0.3 µm along all three).
    const Volume v = pointVolume({21, 21, 21}, {0.3, 0.3, 0.3}, 100, {10, 10, 10}, 1600);
    const Volume c = coarsenVolume(v, {LodReduction::Average});
    EXPECT_EQ(c.size, (std::array<int, 3>{11, 11, 11}));
    EXPECT_EQ(c.at(0, 5, 5, 5), 288);
    // Coarse x = 6 reads fine x = 11, 12, 13: the point is not among its taps.
    EXPECT_EQ(c.at(0, 6, 5, 5), 100);
    // A constant stays that constant (the weights sum to 1).
    const Volume flat = pointVolume({21, 21, 21}, {0.3, 0.3, 0.3}, 100, {3, 3, 3}, 100);
    const Volume cf = coarsenVolume(flat, {LodReduction::Average});
    EXPECT_TRUE(std::all_of(cf.channels[0].voxels.begin(), cf.channels[0].voxels.end(),
                            [](std::uint16_t x) { return x == 100; }));
}

TEST(LodPyramid, MaxReductionKeepsEveryPeak) {
    // The point sits between coarse voxels along x (fine 11 = taps of coarse 5 and 6): the
    // maximum keeps it in both, the average halves it in each.
    const Volume v = pointVolume({21, 21, 5}, {0.3, 0.3, 0.9}, 100, {11, 10, 2}, 4000);
    const Volume m = coarsenVolume(v, {LodReduction::Max});
    const Volume a = coarsenVolume(v, {LodReduction::Average});
    EXPECT_EQ(m.size, (std::array<int, 3>{11, 11, 5}));  // z at 0.9 µm is coarser: kept
    EXPECT_EQ(m.at(0, 5, 5, 2), 4000);
    EXPECT_EQ(m.at(0, 6, 5, 2), 4000);
    EXPECT_EQ(m.at(0, 8, 5, 2), 100);
    EXPECT_EQ(a.at(0, 5, 5, 2), 588);  // 100 + 3900 · 1/4 (x) · 1/2 (y) = 587.5, rounded
    const std::uint16_t top = *std::max_element(m.channels[0].voxels.begin(), m.channels[0].voxels.end());
    EXPECT_EQ(top, 4000);
}

// The reduction straight from its definition: every output voxel from its up to 27 taps, the
// weights 1, 2, 1 multiplied per reduced axis, rounded once (or the maximum of the taps).
Volume bruteForceCoarsen(const Volume& v, const std::vector<LodReduction>& reductions) {
    Volume out;
    out.size = coarserSize(v.size, v.spacing_um);
    out.spacing_um = coarserSpacing(v.size, v.spacing_um);
    out.sample_type = v.sample_type;
    std::array<bool, 3> reduced{};
    for (int a = 0; a < 3; ++a) reduced[a] = out.size[a] != v.size[a];
    int shift = 0;
    for (bool r : reduced) shift += r ? 2 : 0;
    for (std::size_t l = 0; l < v.channels.size(); ++l) {
        Channel c;
        c.voxels.resize(out.voxelCount());
        for (int k = 0; k < out.size[2]; ++k)
            for (int j = 0; j < out.size[1]; ++j)
                for (int i = 0; i < out.size[0]; ++i) {
                    const std::array<int, 3> o{i, j, k};
                    std::uint64_t sum = 0, top = 0;
                    for (int dz = -1; dz <= 1; ++dz)
                        for (int dy = -1; dy <= 1; ++dy)
                            for (int dx = -1; dx <= 1; ++dx) {
                                const std::array<int, 3> d{dx, dy, dz};
                                std::array<int, 3> p{};
                                std::uint64_t w = 1;
                                bool tap = true;
                                for (int a = 0; a < 3; ++a) {
                                    if (!reduced[a]) {
                                        tap = tap && d[a] == 0;
                                        p[a] = o[a];
                                        continue;
                                    }
                                    const int centre = std::min(2 * o[a], v.size[a] - 1);
                                    p[a] = std::clamp(centre + d[a], 0, v.size[a] - 1);
                                    w *= d[a] == 0 ? 2 : 1;
                                }
                                if (!tap) continue;
                                const std::uint64_t x = v.at(int(l), p[0], p[1], p[2]);
                                sum += w * x;
                                top = std::max(top, x);
                            }
                    const bool max = l < reductions.size() && reductions[l] == LodReduction::Max;
                    c.voxels[out.index(i, j, k)] =
                        std::uint16_t(max ? top : shift > 0 ? (sum + (1u << (shift - 1))) >> shift : sum);
                }
        out.channels.push_back(std::move(c));
    }
    return out;
}

TEST(LodPyramid, BothReductionsAreTheirDefinitionOnEveryShape) {
    // Odd and even sizes, axes too short to reduce (1 and 2 samples), z halved and kept,
    // random 16-bit values up to 65535 (the 32-bit sums of 27 taps must not overflow).
    std::uint32_t state = 12345;
    const auto next = [&] {
        state = state * 1664525u + 1013904223u;
        return std::uint16_t(state >> 16);
    };
    struct Shape {
        std::array<int, 3> size;
        std::array<double, 3> spacing;
    };
    const Shape shapes[] = {{{21, 17, 9}, {0.3, 0.3, 0.3}}, {{20, 16, 8}, {0.3, 0.3, 0.3}}, {{19, 12, 7}, {0.2, 0.2, 0.6}},
                            {{2, 9, 5}, {0.3, 0.3, 0.3}},   {{9, 1, 4}, {0.3, 0.3, 0.2}},   {{5, 6, 2}, {0.3, 0.3, 0.3}},
                            {{33, 30, 1}, {0.1, 0.1, 0.1}}};
    for (const Shape& shape : shapes) {
        Volume v;
        v.size = shape.size;
        v.spacing_um = shape.spacing;
        v.sample_type = SampleType::UInt16;
        for (int l = 0; l < 2; ++l) {
            Channel c;
            c.voxels.resize(v.voxelCount());
            for (auto& x : c.voxels) x = next();
            v.channels.push_back(std::move(c));
        }
        const std::vector<LodReduction> reductions{LodReduction::Average, LodReduction::Max};
        const Volume fast = coarsenVolume(v, reductions);
        const Volume slow = bruteForceCoarsen(v, reductions);
        const std::string what = std::to_string(shape.size[0]) + "x" + std::to_string(shape.size[1]) + "x" +
                                 std::to_string(shape.size[2]);
        ASSERT_EQ(fast.size, slow.size) << what;
        EXPECT_EQ(fast.spacing_um, slow.spacing_um) << what;
        for (int l = 0; l < 2; ++l) EXPECT_EQ(fast.channels[l].voxels, slow.channels[l].voxels) << what << " channel " << l;
    }
}

// The finest and the deepest level any sample of any ray lies on, ray by ray as the casters
// step (jitter included): the box's entry and exit, tz_lod_starts' K, from K[0] by each level's
// 2^tz_lod_shift(l).
struct LevelsCast {
    int finest = 1 << 20, deepest = -1;
};
LevelsCast levelsCast(const RenderSetup& setup) {
    const TzRenderParams& p = setup.params;
    const TzCamera& camera = setup.camera;
    const float box_max[3] = {float(p.size[0] - 1) * p.spacing_um[0], float(p.size[1] - 1) * p.spacing_um[1],
                              float(p.size[2] - 1) * p.spacing_um[2]};
    const float origin[3] = {camera.eye[0], camera.eye[1], camera.eye[2]};
    const float theta = tz_pixel_angle(&camera);
    LevelsCast cast;
    for (int y = 0; y < camera.height; ++y)
        for (int x = 0; x < camera.width; ++x) {
            float dir[3];
            tz_ray_direction(&camera, float(x) + 0.5f, float(y) + 0.5f, dir);
            float t_enter = 0, t_exit = 0;
            if (!tz_intersect_box(origin, dir, box_max, &t_enter, &t_exit) || t_exit < 0) continue;
            const float t_start = std::max(t_enter, 0.0f) + (p.jitter ? tz_jitter(x, y) * p.step_um : 0.0f);
            int K[TZ_MAX_LOD_LEVELS];
            tz_lod_starts(p.lod_levels, p.lod_scale_um, theta, t_start, p.step_um, 0, K);
            for (int k = K[0]; t_start + float(k) * p.step_um <= t_exit;) {
                const int level = tz_lod_level(K, p.lod_levels, k);
                cast.finest = std::min(cast.finest, level);
                cast.deepest = std::max(cast.deepest, level);
                k += 1 << tz_lod_shift(level);
            }
        }
    return cast;
}

// lodLevelsReached and lodFirstLevel decide whether a frame may take the single-level kernel:
// the levels they give must hold every level a sample lies on, from inside the volume, just
// outside and far away, at several biases, and be 1 level (0, or a coarser one) where the
// samples are (else the single-level kernel would never help).
TEST(LodLevelsReached, CountsEveryLevelASampleReaches) {
    const Volume v = pointVolume({96, 80, 24}, {0.2, 0.2, 0.5}, 100, {40, 40, 12}, 4000);
    const auto e = v.extentUm();
    int single = 0, several = 0, one_coarser = 0, first_above_0 = 0;
    for (double bias : {-1.0, 0.0, 1.0})
        for (double distance : {0.3, 0.8, 1.5, 3.0, 8.0, 12.0, 30.0}) {
            Scene scene;
            scene.channels.resize(1);
            scene.render.width = 64;
            scene.render.height = 48;
            scene.render.lod = true;
            scene.render.lod_bias = bias;
            scene.camera.eye = Vec3{0.6 * e[0], 0.45 * e[1], 0.5 * e[2] - distance * e[0]};
            scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
            const RenderSetup setup = resolveScene(scene, v);
            ASSERT_GT(setup.params.lod_levels, 2);
            const auto [finest, deepest] = levelsCast(setup);
            ASSERT_GE(deepest, 0) << "no ray met the volume";
            const std::string what = fmt::format("bias {}, distance {}", bias, distance);
            const int reached = lodLevelsReached(setup.params, setup.camera, setup.params.lod_levels);
            EXPECT_GE(reached, deepest + 1) << what;
            EXPECT_LE(reached, deepest + 2) << what << ": too cautious";
            const int first = lodFirstLevel(setup.params, setup.camera, setup.params.lod_levels);
            EXPECT_LE(first, finest) << what;
            EXPECT_GE(first, finest - 1) << what << ": too cautious";
            single += reached == 1;
            several += deepest >= 2;
            one_coarser += first > 0 && first == reached - 1;
            first_above_0 += first > 0;
        }
    EXPECT_GT(single, 0) << "no camera stayed on level 0";
    EXPECT_GT(several, 0) << "no camera reached level 2";
    EXPECT_GT(first_above_0, 0) << "no camera began beyond level 0";
    EXPECT_GT(one_coarser, 0) << "no camera's samples all lay on one coarser level";
}

// ---- Stored levels (OME-Zarr's multiscales) -------------------------------------------------

// What an input stores: level l of `base`'s geometry taken every 2^l-th voxel along the axes
// the pyramid halves (zarr's [::2], ⌈n/2⌉ voxels), each value `value(c, level, x, y, z)`.
class FakeLevels final : public StoredLevelReader {
public:
    std::vector<Volume> volumes;
    bool fail = false;
    mutable int reads = 0;
    Volume read(std::size_t level) const override {
        ++reads;
        if (fail) throw Error("store.zarr: level \"1\": chunk 0.0.0 is truncated");
        return volumes.at(level);
    }
    void readInto(std::size_t level, Volume& into, const std::vector<bool>& channels) const override {
        const Volume v = read(level);
        for (std::size_t c = 0; c < channels.size(); ++c)
            if (channels[c])
                for (int z = 0; z < v.size[2]; ++z)
                    for (int y = 0; y < v.size[1]; ++y)
                        for (int x = 0; x < v.size[0]; ++x)
                            into.channels[c].voxels[into.index(x, y, z)] = v.at(int(c), x, y, z);
    }
};

struct Stored {
    std::shared_ptr<FakeLevels> reader = std::make_shared<FakeLevels>();
    StoredPyramid pyramid;
};

// Stored levels of `volume`: `sizes[l]` voxels with level l's spacing (factor 2^l along x and
// y, and z where `halve_z`), first voxels at the origin unless `offset_um` moves them.
Stored storedLevels(const Volume& volume, const std::vector<std::array<int, 3>>& sizes, bool halve_z,
                    const std::function<int(int c, int l, int x, int y, int z)>& value,
                    std::array<double, 3> offset_um = {0, 0, 0}) {
    Stored s;
    for (std::size_t l = 0; l < sizes.size(); ++l) {
        const double f = double(1 << l);
        const std::array<double, 3> spacing{volume.spacing_um[0] * f, volume.spacing_um[1] * f,
                                            volume.spacing_um[2] * (halve_z ? f : 1)};
        Volume v = l == 0 ? volume
                          : test::makeVolume(sizes[l], spacing, int(volume.channels.size()),
                                             [&](int c, int x, int y, int z) { return value(c, int(l), x, y, z); },
                                             volume.sample_type);
        s.reader->volumes.push_back(v);
        StoredLevel level{std::to_string(l),
                          {std::uint64_t(sizes[l][0]), std::uint64_t(sizes[l][1]), std::uint64_t(sizes[l][2])},
                          spacing,
                          l == 0 ? std::array<double, 3>{0, 0, 0} : offset_um};
        s.pyramid.levels.push_back(level);
    }
    s.pyramid.reader = s.reader;
    s.pyramid.channels.assign(volume.channels.size(), true);
    return s;
}

int storedValue(int c, int l, int x, int y, int z) { return 200 + 10 * c + 5 * l + (x + 2 * y + 3 * z) % 7; }

// The pyramid's geometry is the rule: a stored level fits where its voxels lie where the
// pyramid's do, in level 0's voxels, and it holds every one of them inside the box.
TEST(StoredLevels, FitWhereTheirVoxelsLieWhereThePyramidsDo) {
    // 24 × 21 × 12 at 0.5 × 0.5 × 1.5 µm: z is not halved at first; x even, y odd.
    const Volume v = test::makeVolume({24, 21, 12}, {0.5, 0.5, 1.5}, 1, [](int, int x, int, int) { return x; });
    const auto size1 = coarserSize(v.size, v.spacing_um);
    const auto spacing1 = coarserSpacing(v.size, v.spacing_um);
    ASSERT_EQ(size1, (std::array<int, 3>{13, 11, 12}));
    const auto mismatch = [&](std::array<int, 3> stored_size, std::array<double, 3> offset = {0, 0, 0},
                              double factor = 2, double z_factor = 1) {
        Stored s = storedLevels(v, {v.size, stored_size}, false, storedValue, offset);
        s.pyramid.levels[1].spacing_um = {0.5 * factor, 0.5 * factor, 1.5 * z_factor};
        return storedLevelMismatch(s.pyramid, 1, v, size1, spacing1);
    };
    // zarr's [::2]: ⌈24/2⌉ = 12 along x (the pyramid's 13th voxel lies past the box), ⌈21/2⌉ = 11 along y.
    EXPECT_EQ(mismatch({12, 11, 12}), std::nullopt);
    EXPECT_EQ(mismatch({13, 11, 12}), std::nullopt);  // the pyramid's own count
    // y: the pyramid's last voxel lies on the box's end (2 · 10 = 20): it must be stored.
    EXPECT_NE(mismatch({12, 10, 12}), std::nullopt);
    EXPECT_NE(mismatch({14, 11, 12}), std::nullopt);  // more than the pyramid's
    EXPECT_NE(mismatch({12, 11, 11}), std::nullopt);  // z kept: every section
    EXPECT_NE(mismatch({12, 11, 6}, {0, 0, 0}, 2, 2), std::nullopt);  // z halved, the pyramid keeps it
    EXPECT_NE(mismatch({8, 7, 12}, {0, 0, 0}, 3), std::nullopt);  // every third voxel
    // Averaged over 2 × 2 with the coarse voxel at the pair's centre: half a fine voxel off.
    const auto off = mismatch({12, 11, 12}, {0.25, 0.25, 0});
    ASSERT_NE(off, std::nullopt);
    EXPECT_NE(off->find("0.5 of level 0's voxels"), std::string::npos) << *off;
    // A level 0 that is not the volume (another input's, or cropped).
    Stored s = storedLevels(v, {{24, 20, 12}, {12, 10, 12}}, false, storedValue);
    EXPECT_NE(storedLevelMismatch(s.pyramid, 1, v, size1, spacing1), std::nullopt);
    EXPECT_NE(storedLevelMismatch(s.pyramid, 2, v, size1, spacing1), std::nullopt);  // no such level
    // --spacing overrides the file's: the stored levels still fit, as level 0's multiples.
    Volume respaced = v;
    respaced.spacing_um = {0.1, 0.1, 0.3};
    s = storedLevels(v, {v.size, {12, 11, 12}}, false, storedValue);
    EXPECT_EQ(storedLevelMismatch(s.pyramid, 1, respaced, coarserSize(respaced.size, respaced.spacing_um),
                                  coarserSpacing(respaced.size, respaced.spacing_um)),
              std::nullopt);
}

// The pyramid takes the averaged channels of the levels that fit, their last voxel repeated
// where they hold one fewer; maximum channels, and channels the stored levels no longer show,
// are built; a level that cannot be read is built, with a warning.
TEST(StoredLevels, ThePyramidTakesTheAveragedChannelsOfTheLevelsThatFit) {
    const Volume v = test::makeVolume({32, 24, 10}, {0.4, 0.4, 0.4}, 3,
                                      [](int c, int x, int y, int z) { return (x * 3 + y * 5 + z * 7 + c) % 50; }, SampleType::UInt8);
    // Levels 1 and 2 as [::2] and [::4] (z halved too: its spacing is not coarser); level 3 off by a voxel.
    ASSERT_EQ(coarserSize(v.size, v.spacing_um), (std::array<int, 3>{17, 13, 6}));
    Stored s = storedLevels(v, {v.size, {16, 12, 5}, {8, 6, 3}, {4, 3, 2}}, true, storedValue);
    s.pyramid.levels[3].translation_um = {0.4, 0, 0};
    const std::vector<LodReduction> reductions{LodReduction::Average, LodReduction::Max, LodReduction::Average};
    s.pyramid.channels = {true, true, false};  // channel 2 pre-processed
    const LodPyramid pyramid(v, 4, reductions, &s.pyramid);
    ASSERT_EQ(pyramid.levels(), 4);
    const LodPyramid built(v, 4, reductions);
    for (int l = 1; l < 4; ++l) {
        const Volume& level = pyramid.level(l);
        ASSERT_EQ(level.size, built.level(l).size) << l;
        EXPECT_EQ(level.spacing_um, built.level(l).spacing_um) << l;
        EXPECT_EQ(pyramid.fromStore(l, 0), l < 3) << l;
        EXPECT_FALSE(pyramid.fromStore(l, 1)) << l;
        EXPECT_FALSE(pyramid.fromStore(l, 2)) << l;
        const Volume& stored = s.reader->volumes[std::size_t(l)];
        std::size_t wrong = 0;
        for (int z = 0; z < level.size[2]; ++z)
            for (int y = 0; y < level.size[1]; ++y)
                for (int x = 0; x < level.size[0]; ++x) {
                    if (l == 3) continue;  // built from the stored level 2: below
                    const int expected =
                        stored.at(0, std::min(x, stored.size[0] - 1), std::min(y, stored.size[1] - 1), std::min(z, stored.size[2] - 1));
                    wrong += level.at(0, x, y, z) != expected;
                }
        EXPECT_EQ(wrong, 0u) << "level " << l;
        // Built from the level above, as without a store (the maximum of level 1 is of level 0).
        EXPECT_EQ(level.channels[1].voxels, coarsenVolume(pyramid.level(l - 1), reductions).channels[1].voxels) << l;
        EXPECT_EQ(level.channels[2].voxels, coarsenVolume(pyramid.level(l - 1), reductions).channels[2].voxels) << l;
    }
    // Level 3 is built from the stored level 2.
    EXPECT_EQ(pyramid.level(3).channels[0].voxels, coarsenVolume(pyramid.level(2), reductions).channels[0].voxels);
    EXPECT_NE(pyramid.level(3).channels[0].voxels, built.level(3).channels[0].voxels);

    // A store that cannot be read: every level built, as without one, after one try.
    s.reader->fail = true;
    s.reader->reads = 0;
    const LodPyramid fallback(v, 4, reductions, &s.pyramid);
    EXPECT_EQ(s.reader->reads, 1);
    for (int l = 1; l < 4; ++l) {
        EXPECT_FALSE(fallback.fromStore(l, 0));
        for (int c = 0; c < 3; ++c) EXPECT_EQ(fallback.level(l).channels[std::size_t(c)].voxels, built.level(l).channels[std::size_t(c)].voxels);
    }
    // No averaged channel the store shows: nothing read.
    s.reader->fail = false;
    s.reader->reads = 0;
    s.pyramid.channels = {false, true, false};
    const LodPyramid none(v, 3, reductions, &s.pyramid);
    EXPECT_EQ(s.reader->reads, 0);
    EXPECT_EQ(none.level(1).channels[0].voxels, built.level(1).channels[0].voxels);
}

}  // namespace
}  // namespace tinviz
