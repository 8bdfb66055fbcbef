#include "reference/reference_caster.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "host/accel/acceleration.h"
#include "host/error.h"
#include "host/sampling/adaptive_sampling.h"

namespace tinviz {

namespace {

// The eight vertex values of cell (i, j, k) of one channel, in the paper's labels (E3).
void fetchCell(const Volume& volume, int channel, int i, int j, int k, float v[8]) {
    const auto at = [&](int di, int dj, int dk) {
        return float(volume.at(channel, i + di, j + dj, k + dk));
    };
    v[0] = at(0, 0, 0);
    v[1] = at(1, 0, 0);
    v[2] = at(0, 1, 0);
    v[3] = at(0, 0, 1);
    v[4] = at(1, 0, 1);
    v[5] = at(0, 1, 1);
    v[6] = at(1, 1, 0);
    v[7] = at(1, 1, 1);
}

}  // namespace

namespace {

// The interpolated value of channel l at ray parameter t (iso surfaces' bisection).
float valueAt(const Volume& volume, int l, const float og[3], const float dg[3], float t, const tz_int32 last_cell[3],
              float v[8], float frac[3]) {
    tz_int32 cell[3];
    tz_locate(og, dg, t, last_cell, cell, frac);
    fetchCell(volume, l, cell[0], cell[1], cell[2], v);
    return tz_trilinear(v, frac[0], frac[1], frac[2]);
}

}  // namespace

RayResult castReferenceRay(const Volume& volume, const RenderSetup& setup, const float origin[3],
                           const float dir[3], float first_offset, const LodPyramid* pyramid) {
    const TzRenderParams& p = setup.params;
    const int channels = p.size[3];
    RayResult ray;
    tz_int32 modes[TZ_MAX_CHANNELS] = {};
    float mip_max[TZ_MAX_CHANNELS] = {};
    float iso_depth[TZ_MAX_CHANNELS];
    bool any_other_mode = false;
    for (int l = 0; l < channels; ++l) {
        ray.tau[l] = 1.0f;
        modes[l] = p.channels[l].mode;
        iso_depth[l] = 1e30f;
        any_other_mode = any_other_mode || modes[l] != TZ_MODE_COMPOSITE;
    }

    float box_max[3];
    for (int a = 0; a < 3; ++a) box_max[a] = float(p.size[a] - 1) * p.spacing_um[a];
    float t_enter = 0, t_exit = 0;
    ray.hit = tz_intersect_box(origin, dir, box_max, &t_enter, &t_exit) && t_exit >= 0.0f;
    // Clipping keeps one interval of the ray; the samples outside it are left out.
    float t_low = 0, t_high = 0;
    const bool kept = tz_clip_interval(origin, dir, p.crop_min, p.crop_max, &p.clip_planes[0][0], p.clip_plane_count,
                                       &t_low, &t_high);

    if (ray.hit && kept) {
        // An eye inside the volume starts sampling at the eye itself; jittered sampling moves
        // the first sample by a fraction of the step (tz_jitter).
        const float t_start = std::max(t_enter, 0.0f) + first_offset * p.step_um;
        const float t_end = std::min(t_exit, t_high);
        const int k_first = tz_first_sample(t_start, t_low, p.step_um);
        ray.first_t = t_start;
        // Level of detail: the first sample index of each level along this ray (tz_lod_starts).
        const tz_int32 levels = p.lod_levels > 1 ? p.lod_levels : 1;
        if (levels > 1 && (pyramid == nullptr || pyramid->levels() < levels))
            throw Error("internal: a level-of-detail render needs the volume's pyramid");
        tz_int32 K[TZ_MAX_LOD_LEVELS];
        tz_lod_starts(levels, p.lod_scale_um, tz_pixel_angle(&setup.camera), t_start, p.step_um, k_first, K);
        int level = -1;
        const Volume* data = &volume;
        float spacing[3] = {}, og[3] = {}, dg[3] = {}, inv_spacing[3] = {};
        tz_int32 last_cell[3] = {};
        float alpha[TZ_MAX_CHANNELS];
        float rgb[3 * TZ_MAX_CHANNELS];
        // Sample k sits at t_start + k·step: computing it from k (not by accumulating the
        // step) keeps the positions exact on long rays. Level l takes every 2^tz_lod_shift(l)-th k, from K[0]:
        // k_first, or later where the ray begins on a coarser level (tz_lod_starts).
        for (int k = K[0];; k += 1 << tz_lod_shift(level)) {
            const float t = t_start + float(k) * p.step_um;
            if (t > t_end) break;
            ++ray.samples;
            if (const int lev = tz_lod_level(K, levels, k); lev != level) {
                // The ray in this level's grid. Level 0 is the setup's own volume and spacing.
                level = lev;
                data = level == 0 ? &volume : &pyramid->level(level);
                for (int a = 0; a < 3; ++a) {
                    spacing[a] = level == 0 ? p.spacing_um[a] : float(data->spacing_um[a]);
                    inv_spacing[a] = 1.0f / spacing[a];
                    last_cell[a] = level == 0 ? p.size[a] - 2 : data->size[a] - 2;
                }
                tz_grid_ray(origin, dir, spacing, og, dg);
            }

            // The cell holding the sample, its local coordinates and E3's weights: shared by
            // all channels.
            tz_int32 cell[3];
            float frac[3];
            float weights[8];
            tz_locate(og, dg, t, last_cell, cell, frac);
            tz_trilinear_weights(frac[0], frac[1], frac[2], weights);

            for (int l = 0; l < channels; ++l) {
                const TzChannelParams& ch = p.channels[l];
                alpha[l] = 0.0f;  // only composite channels take part in E6
                // A finished iso or MIP channel is left alone; composite channels go on until
                // every channel is done (their share of E6 depends on all of them).
                if (modes[l] != TZ_MODE_COMPOSITE && tz_channel_done(modes[l], ray.tau[l], mip_max[l], p.termination_tau))
                    continue;
                const float* table = setup.tables.data() + ch.lut_offset;
                float v[8];
                fetchCell(*data, l, cell[0], cell[1], cell[2], v);
                const float value = tz_interpolate(v, weights);

                if (modes[l] == TZ_MODE_ISO) {
                    if (!(value >= ch.iso_value)) continue;
                    // The surface lies between the sample before (below the value) and this
                    // one: halve that step. The first sample has no sample before it.
                    float lo = t - tz_lod_step_before(K, levels, k, p.step_um), hi = t, hv[8], hfrac[3];
                    if (k > K[0])
                        for (int i = 0; i < TZ_ISO_BISECTIONS; ++i) {
                            const float mid = 0.5f * (lo + hi);
                            (valueAt(*data, l, og, dg, mid, last_cell, hv, hfrac) >= ch.iso_value ? hi : lo) = mid;
                        }
                    valueAt(*data, l, og, dg, hi, last_cell, hv, hfrac);
                    float g[3];
                    if (p.shading) tz_physical_gradient(hv, hfrac, inv_spacing, g);
                    tz_sample_rgb(&p, &ch, setup.color_tables.data(), tz_window(ch.iso_value, ch.window_low, ch.window_high),
                                  p.shading ? g : nullptr, dir, ray.composite + 3 * l);
                    ray.tau[l] = 0.0f;
                    iso_depth[l] = hi;
                    continue;
                }

                // The interpolated value's place in the window: for the opacity (post-
                // classification), a colour ramp, and MIP.
                const float u = tz_window(value, ch.window_low, ch.window_high);
                float step_alpha;  // the tables hold opacity per step (see resolveScene)
                if (p.classification == TZ_PRE_CLASSIFICATION) {
                    // The paper: classify the vertices, interpolate their opacities.
                    float a8[8];
                    for (int n = 0; n < 8; ++n)
                        a8[n] = tz_lookup(table, ch.lut_size, tz_window(v[n], ch.window_low, ch.window_high));
                    step_alpha = tz_interpolate(a8, weights);
                } else {
                    step_alpha = tz_lookup(table, ch.lut_size, u);
                }
                step_alpha = tz_lod_alpha(step_alpha, level);  // a coarser level's sample spans 2^tz_lod_shift(level) steps
                if (modes[l] == TZ_MODE_MIP) {
                    // The opacity table gates which samples count: what it makes transparent
                    // (background, noise) never becomes the maximum.
                    if (step_alpha > 0.0f) mip_max[l] = std::max(mip_max[l], u);
                    continue;
                }

                // Additive is emission only, unshaded: fluorescence glows, it does not reflect.
                const bool shaded = p.shading && step_alpha > 0.0f && modes[l] == TZ_MODE_COMPOSITE;
                float g[3];
                if (shaded) tz_physical_gradient(v, frac, inv_spacing, g);
                tz_sample_rgb(&p, &ch, setup.color_tables.data(), u, shaded ? g : nullptr, dir, rgb + 3 * l);
                if (modes[l] == TZ_MODE_ADDITIVE) {
                    for (int c = 0; c < 3; ++c) ray.composite[3 * l + c] += rgb[3 * l + c] * step_alpha;
                    continue;
                }
                alpha[l] = step_alpha;
            }

            tz_composite_sample(channels, alpha, rgb, ray.tau, ray.composite, ray.combined);

            bool done = true;
            for (int l = 0; l < channels && done; ++l)
                done = tz_channel_done(modes[l], ray.tau[l], mip_max[l], p.termination_tau);
            if (done) break;
        }
    }
    if (any_other_mode) {
        for (int l = 0; l < channels; ++l)
            if (modes[l] == TZ_MODE_MIP) tz_mip_color(&p.channels[l], setup.color_tables.data(), mip_max[l], ray.composite + 3 * l);
        tz_combine_modes(channels, modes, ray.composite, iso_depth, ray.combined);
    }
    ray.coverage = tz_ray_coverage(channels, modes, ray.tau, ray.composite);
    tz_composite_background(channels, p.background, ray.tau, ray.composite, ray.combined);
    return ray;
}

RayResult castReferencePixel(const Volume& volume, const RenderSetup& setup, int x, int y, const LodPyramid* pyramid) {
    float dir[3];
    tz_ray_direction(&setup.camera, float(x) + 0.5f, float(y) + 0.5f, dir);
    const float offset = setup.params.jitter ? tz_jitter(x, y) : 0.0f;
    return castReferenceRay(volume, setup, setup.camera.eye, dir, offset, pyramid);
}

RenderResult renderReference(const Volume& volume, const RenderSetup& setup) {
    std::optional<LodPyramid> levels;
    if (setup.params.lod_levels > 1) levels.emplace(volume, setup.params.lod_levels, lodReductions(setup));
    return renderReference(volume, setup, levels ? &*levels : nullptr);
}

RenderResult renderReference(const Volume& volume, const RenderSetup& setup, const LodPyramid* pyramid) {
    const int w = setup.camera.width, h = setup.camera.height;
    const int channels = setup.channel_count();
    if (setup.sampling == Sampling::Adaptive) {
        // The same refinement as the OpenCL renderer's (host/sampling/adaptive_sampling.cpp).
        const CastPixels cast = [&](PixelBatch& batch) {
            const std::size_t n = batch.size();
            for (std::size_t i = 0; i < n; ++i) {
                const RayResult ray =
                    castReferencePixel(volume, setup, PixelBatch::x(batch.pixels[i]), PixelBatch::y(batch.pixels[i]), pyramid);
                for (int l = 0; l < channels; ++l)
                    std::copy_n(ray.composite + 3 * l, 3, &batch.channel_rgb[(std::size_t(l) * n + i) * 3]);
                std::copy_n(ray.combined, 3, &batch.combined[i * 3]);
                batch.opacity[i] = ray.coverage;
            }
        };
        if (setup.adaptive_pixels) return renderListed(w, h, channels, *setup.adaptive_pixels, cast);
        const std::array<int, 3> cells{setup.params.size[0] - 1, setup.params.size[1] - 1, setup.params.size[2] - 1};
        const auto footprint = materialFootprint(occupiedCells(volume, setup), cells, setup.params.spacing_um, setup.camera);
        return renderAdaptive(w, h, channels, setup.adaptive_tolerance, cast, &footprint);
    }
    RenderResult result;
    result.channels.assign(std::size_t(channels), Image(w, h));
    result.combined = Image(w, h);
    result.rays_cast = static_cast<long long>(w) * h;
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            const RayResult ray = castReferencePixel(volume, setup, x, y, pyramid);
            for (int l = 0; l < channels; ++l)
                std::copy_n(ray.composite + 3 * l, 3, result.channels[l].pixel(x, y));
            std::copy_n(ray.combined, 3, result.combined.pixel(x, y));
        }
    }
    return result;
}

}  // namespace tinviz
