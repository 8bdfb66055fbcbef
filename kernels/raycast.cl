/* raycast.cl — the multichannel ray casting kernel: one work-item per pixel.
 *
 * All channels share the ray, the cell lookup and the trilinear weights (METHOD §5); only
 * classification, shading and accumulation are per channel. It computes what
 * reference/reference_caster.cpp computes, sample for sample, using the same shared maths
 * (tinviz_shared.h); the accelerations only leave out samples that contribute nothing.
 *
 * Compile-time parameters (defaults make the file compile on its own):
 *   TZ_CHANNELS   channel count (1..TZ_MAX_CHANNELS); fixed per program so the per-channel
 *                 loops unroll and the private arrays stay in registers
 *   TZ_SAMPLE_T   uchar for 8-bit data, ushort for 16-bit
 *   TZ_BRICK_CACHE 1: level 0 is read from the brick cache (TzBrickCacheParams), the kernels'
 *                 level 0 where a brick is not resident; frames with one level and no iso
 *                 channel only (the host sees to both)
 */
#ifndef TZ_CHANNELS
#define TZ_CHANNELS 3
#endif
#ifndef TZ_SAMPLE_T
#define TZ_SAMPLE_T ushort
#endif
#ifndef TZ_BRICK_CACHE
#define TZ_BRICK_CACHE 0
#endif

#include "tinviz_shared.h"

/* Voxels are bricked (E9); channels interleaved per voxel (the default: one address serves all
 * channels) or kept in planes, as TzGridParams' strides say. */
kernel void tz_raycast(TZ_RAYCAST_ARGUMENTS
#if TZ_BRICK_CACHE
                       , TZ_BRICK_CACHE_ARGUMENTS
#endif
                       ) {
    /* pixel_count == 0: one work-item per pixel of the frame (2-D range), images at frame
     * layout. Otherwise adaptive sampling's pass (host/sampling/adaptive_sampling.h): a 1-D
     * range over the listed pixels (x | y << 16), results packed in list order. */
    int x, y, pixel, plane;
    if (pixel_count > 0) {
        const int i = (int)get_global_id(0);
        if (i >= pixel_count) return;
        x = (int)(pixel_list[i] & 0xffffu);
        y = (int)(pixel_list[i] >> 16);
        pixel = i;
        plane = pixel_count;
    } else {
        x = (int)get_global_id(0);
        y = (int)get_global_id(1);
        if (x >= camera.width || y >= camera.height) return;
        pixel = y * camera.width + x;
        plane = camera.width * camera.height;
    }

    float dir[3];
    tz_ray_direction(&camera, (float)x + 0.5f, (float)y + 0.5f, dir);
    const float origin[3] = {camera.eye[0], camera.eye[1], camera.eye[2]};

    float tau[TZ_MAX_CHANNELS];
    float composite[3 * TZ_MAX_CHANNELS];
    float combined[3] = {0.0f, 0.0f, 0.0f};
    int modes[TZ_MAX_CHANNELS];
    float mip_max[TZ_MAX_CHANNELS], iso_depth[TZ_MAX_CHANNELS];
    int any_other_mode = 0;
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        tau[l] = 1.0f;
        composite[3 * l] = composite[3 * l + 1] = composite[3 * l + 2] = 0.0f;
        modes[l] = params->channels[l].mode;
        mip_max[l] = 0.0f;
        iso_depth[l] = 1e30f;
        any_other_mode |= modes[l] != TZ_MODE_COMPOSITE;
    }

    const float spacing[3] = {params->spacing_um[0], params->spacing_um[1], params->spacing_um[2]};
    const float box_max[3] = {(float)(params->size[0] - 1) * spacing[0],
                              (float)(params->size[1] - 1) * spacing[1],
                              (float)(params->size[2] - 1) * spacing[2]};
    float t_enter = 0.0f, t_exit = 0.0f;
    const int hit = tz_intersect_box(origin, dir, box_max, &t_enter, &t_exit) && t_exit >= 0.0f;
    /* Clipping keeps one interval of the ray (tz_clip_interval). */
    const float crop_min[3] = {params->crop_min[0], params->crop_min[1], params->crop_min[2]};
    const float crop_max[3] = {params->crop_max[0], params->crop_max[1], params->crop_max[2]};
    float planes[4 * TZ_MAX_CLIP_PLANES];
    for (int i = 0; i < 4 * params->clip_plane_count; ++i) planes[i] = params->clip_planes[i / 4][i % 4];
    float t_low = 0.0f, t_high = 0.0f;
    const int kept = tz_clip_interval(origin, dir, crop_min, crop_max, planes, params->clip_plane_count, &t_low, &t_high);

    if (hit && kept) {
        const float step = params->step_um;
        const float t_start = fmax(t_enter, 0.0f) + (params->jitter ? tz_jitter(x, y) * step : 0.0f);
        const float t_end = fmin(t_exit, t_high);
        const int k_first = tz_first_sample(t_start, t_low, step);
        const int skip_empty = (accelerations & TZ_SKIP_EMPTY_SPACE) != 0u;
        const int use_homogeneous = (accelerations & TZ_HOMOGENEOUS_CELLS) != 0u;
        const float termination =
            (accelerations & TZ_EARLY_TERMINATION) != 0u ? params->termination_tau : 0.0f;
        /* Level of detail (tz_lod_starts): level l from sample index K[l], every 2^tz_lod_shift(l)-th k. */
        const int levels = params->lod_levels > 1 ? params->lod_levels : 1;
        int K[TZ_MAX_LOD_LEVELS];
        tz_lod_starts(levels, params->lod_scale_um, tz_pixel_angle(&camera), t_start, step, k_first, K);
        /* What depends on the level: its grid, buffers' parts and step. */
        int level = -1;
        global const TZ_SAMPLE_T* level_voxels = voxels;
        global const uint *G = brick_tables, *H = brick_tables, *I = brick_tables;
        uint voxel_stride = 1u, channel_stride = 1u;
        int cells_x = 1, cells_y = 1, cell_offset = 0;
        float og[3], dg[3], inv_spacing[3], level_step = step, unit = 1.0f;
        int last_cell[3];

        /* A ray takes a few samples per cell: what depends on the cell alone (its flags and
         * the vertex values of the channels active in it) is fetched once per cell. */
        int cached_cell = -1;
        uint active = 0u;      /* channels that may contribute in the cell */
        int homogeneous = 0;
        float values[8 * TZ_CHANNELS];
#if TZ_BRICK_CACHE
        /* Level 0 at full resolution, brick by brick: its grid, and the brick and cell last
         * read from it. `resident` says which of the two grids the sample was read from. */
        float og0[3], dg0[3], inv_spacing0[3];
        int last_cell0[3];
        {
            const float spacing0[3] = {cache->spacing_um[0], cache->spacing_um[1], cache->spacing_um[2]};
            tz_grid_ray(origin, dir, spacing0, og0, dg0);
            for (int a = 0; a < 3; ++a) {
                inv_spacing0[a] = 1.0f / spacing0[a];
                last_cell0[a] = cache->cells[a] - 1;
            }
        }
        const int E = TZ_CACHE_BRICK_EDGE, A = TZ_CACHE_SLOT_EDGE;
        int cached_brick = -1, cached_cell0 = -1, resident = 0;
        uint brick_channels = 0u, brick_slot = TZ_NOT_RESIDENT;
#endif

        for (int k = K[0];; k += 1 << tz_lod_shift(level)) { /* K[0]: k_first, or where a coarser level begins */
            const float t = t_start + (float)k * step;
            if (t > t_end) break;
            const int lev = tz_lod_level(K, levels, k);
            if (lev != level) {
                level = lev;
                constant const TzGridParams* lg = grid + level;
                level_voxels = voxels + lg->voxel_offset;
                G = brick_tables + lg->table_offset[0];
                H = brick_tables + lg->table_offset[1];
                I = brick_tables + lg->table_offset[2];
                voxel_stride = (uint)lg->voxel_stride;
                channel_stride = (uint)lg->channel_stride;
                cells_x = lg->cells[0];
                cells_y = lg->cells[1];
                cell_offset = lg->cell_offset;
                unit = lg->distance_unit_um;
                const float level_spacing[3] = {lg->spacing_um[0], lg->spacing_um[1], lg->spacing_um[2]};
                tz_grid_ray(origin, dir, level_spacing, og, dg);
                for (int a = 0; a < 3; ++a) {
                    inv_spacing[a] = 1.0f / level_spacing[a];
                    last_cell[a] = lg->cells[a] - 1;
                }
                level_step = step * (float)(1 << tz_lod_shift(level));
            }

            int cell[3];
            float frac[3]; /* local coordinates in the cell ("local" is an OpenCL keyword) */
#if TZ_BRICK_CACHE
            {
                int cell0[3];
                tz_locate(og0, dg0, t, last_cell0, cell0, frac);
                const int b[3] = {cell0[0] / E, cell0[1] / E, cell0[2] / E};
                const int brick = (b[2] * cache->bricks[1] + b[1]) * cache->bricks[0] + b[0];
                if (brick != cached_brick) {
                    cached_brick = brick;
                    brick_channels = brick_masks[brick];
                    brick_slot = page_table[brick];
                    /* What the frame touched: the host makes these resident for the next. */
                    if (brick_channels != 0u) wanted_bricks[brick] = (uchar)1;
                }
                if (brick_channels == 0u) {
                    /* Every cell of the brick is transparent in every channel: on to its far
                     * side. The sample taken is the last one before the exit, less one, so
                     * that rounding never jumps a sample of the next brick. */
                    if (skip_empty) {
                        float exit = 1e30f;
                        for (int a = 0; a < 3; ++a) {
                            if (dg0[a] > 0.0f) exit = fmin(exit, ((float)((b[a] + 1) * E) - og0[a]) / dg0[a]);
                            if (dg0[a] < 0.0f) exit = fmin(exit, ((float)(b[a] * E) - og0[a]) / dg0[a]);
                        }
                        const int before_exit = (int)ceil((exit - t_start) / step) - 2;
                        if (before_exit > k) k = before_exit;
                    }
                    continue;
                }
                resident = brick_slot != TZ_NOT_RESIDENT;
                if (resident) {
                    const int cell_index0 = (cell0[2] * cache->cells[1] + cell0[1]) * cache->cells[0] + cell0[0];
                    if (cell_index0 != cached_cell0) {
                        cached_cell0 = cell_index0;
                        cached_cell = -1;
                        /* All channels are read, and the cell is homogeneous when all eight
                         * vertices agree in every channel (the flags' definition), so that a
                         * frame with every brick resident is the uncapped frame bit for bit. */
                        const uint C = (uint)TZ_CHANNELS, dx = C, dy = (uint)A * C, dz = (uint)(A * A) * C;
                        const uint base = brick_slot * (uint)cache->slot_samples +
                                          ((uint)(((cell0[2] - b[2] * E) * A + cell0[1] - b[1] * E) * A) +
                                           (uint)(cell0[0] - b[0] * E)) * C;
                        const uint address[8] = {base,           base + dx,      base + dy,      base + dz,
                                                 base + dx + dz, base + dy + dz, base + dx + dy, base + dx + dy + dz};
                        int equal = 1;
                        for (int l = 0; l < TZ_CHANNELS; ++l)
                            for (int n = 0; n < 8; ++n) {
                                values[8 * l + n] = (float)cache_voxels[address[n] + (uint)l];
                                equal &= values[8 * l + n] == values[8 * l];
                            }
                        homogeneous = use_homogeneous && equal;
                        active = brick_channels;
                        for (int l = 0; l < TZ_CHANNELS; ++l)
                            if (modes[l] == TZ_MODE_MIP && skip_empty) { /* as below */
                                float top = values[8 * l];
                                for (int n = 1; n < 8; ++n) top = fmax(top, values[8 * l + n]);
                                constant const TzChannelParams* ch = &params->channels[l];
                                if (tz_window(top, ch->window_low, ch->window_high) <= mip_max[l]) active &= ~(1u << l);
                            }
                    }
                }
            }
            if (!resident) { /* the kernels' level 0 stands in for a brick not resident */
#else
            {
#endif
            tz_locate(og, dg, t, last_cell, cell, frac);
            /* Cells are numbered across the levels (cell_offset): the cache below, the
             * distance field, the masks and the flags all index by it. */
            const int cell_index = cell_offset + (cell[2] * cells_y + cell[1]) * cells_x + cell[0];

            if (cell_index != cached_cell) {
#if TZ_BRICK_CACHE
                cached_cell0 = -1;
#endif
                active = (1u << TZ_CHANNELS) - 1u; /* all, when skipping is off */
                if (skip_empty) {
                    const uint free_cells = distance_field[cell_index];
                    if (free_cells > 0u) {
#if TZ_BRICK_CACHE
                        /* Free at the coarser level, not necessarily in level 0's bricks
                         * within that radius: no jump, only this sample is left out. */
                        continue;
#endif
                        /* Every point closer than free_cells·unit to this sample lies in cells
                         * that classify to zero opacity in every channel, so the samples
                         * strictly inside that radius add nothing: jump over them. */
                        const float free_um = (float)free_cells * unit;
                        const int jump = (int)ceil(free_um / level_step) - 1;
                        /* To the first sample of the ray's set past the jump (tz_lod_next);
                         * the loop's increment follows. */
                        if (jump > 0) k = tz_lod_jump(K, levels, level, k, jump) - (1 << tz_lod_shift(level));
                        continue;
                    }
                    /* Channels transparent everywhere in the cell are left out. */
                    active = channel_masks[cell_index];
                }
                cached_cell = cell_index;
                homogeneous = use_homogeneous &&
                              ((homogeneous_flags[cell_index >> 5] >> (cell_index & 31)) & 1u);
                /* The 8 vertex addresses (E9), in the paper's labels v0..v7. */
                const uint g0 = G[cell[0]], g1 = G[cell[0] + 1];
                const uint h0 = H[cell[1]], h1 = H[cell[1] + 1];
                const uint i0 = I[cell[2]], i1 = I[cell[2] + 1];
                const uint address[8] = {g0 + h0 + i0, g1 + h0 + i0, g0 + h1 + i0, g0 + h0 + i1,
                                         g1 + h0 + i1, g0 + h1 + i1, g1 + h1 + i0, g1 + h1 + i1};
                for (int l = 0; l < TZ_CHANNELS; ++l) {
                    if (((active >> l) & 1u) == 0u) continue;
                    if (homogeneous) {
                        /* All vertices equal in every channel: one fetch. */
                        const float value = (float)level_voxels[address[0] * voxel_stride + l * channel_stride];
                        for (int n = 0; n < 8; ++n) values[8 * l + n] = value;
                    } else {
                        for (int n = 0; n < 8; ++n)
                            values[8 * l + n] = (float)level_voxels[address[n] * voxel_stride + l * channel_stride];
                    }
                    /* MIP: a cell whose vertices all lie at or below the running maximum
                     * cannot raise it (trilinear values stay within their vertices'). */
                    if (modes[l] == TZ_MODE_MIP && skip_empty) {
                        float top = values[8 * l];
                        for (int n = 1; n < 8; ++n) top = fmax(top, values[8 * l + n]);
                        constant const TzChannelParams* ch = &params->channels[l];
                        if (tz_window(top, ch->window_low, ch->window_high) <= mip_max[l]) active &= ~(1u << l);
                    }
                }
            }
            }
            if (active == 0u) continue; /* near material, but none in this cell */

            float weights[8]; /* E3's weights: once per sample, for all channels */
            tz_trilinear_weights(frac[0], frac[1], frac[2], weights);
            float alpha[TZ_MAX_CHANNELS];
            float rgb[3 * TZ_MAX_CHANNELS];
            for (int l = 0; l < TZ_CHANNELS; ++l) {
                alpha[l] = 0.0f; /* transparent everywhere in this cell, or not a composite channel */
                if (((active >> l) & 1u) == 0u) continue;
                if (modes[l] != TZ_MODE_COMPOSITE && tz_channel_done(modes[l], tau[l], mip_max[l], termination))
                    continue;
                constant const TzChannelParams* ch = &params->channels[l];
                global const float* table = tables + ch->lut_offset;
                const float* v = values + 8 * l;
                if (modes[l] == TZ_MODE_ISO) {
                    /* Interpolated even in homogeneous cells, as the reference: the test
                     * against the iso value must not depend on rounding. */
                    if (!(tz_interpolate(v, weights) >= ch->iso_value)) continue;
                    iso_depth[l] = tz_iso_surface(level_voxels, G, H, I, (int)voxel_stride, (int)channel_stride, l,
                                                  params, color_tables, og, dg, dir, t, k > K[0],
                                                  tz_lod_step_before(K, levels, k, step), last_cell, inv_spacing,
                                                  composite + 3 * l);
                    tau[l] = 0.0f;
                    continue;
                }
                float step_alpha; /* the tables hold opacity per step */
                float u;          /* the sample's place in the window (for a colour ramp) */
                if (homogeneous) {
                    u = tz_window(v[0], ch->window_low, ch->window_high);
                    step_alpha = tz_lookup(table, ch->lut_size, u);
                } else if (params->classification == TZ_PRE_CLASSIFICATION) {
                    float a8[8];
                    for (int n = 0; n < 8; ++n)
                        a8[n] = tz_lookup(table, ch->lut_size,
                                          tz_window(v[n], ch->window_low, ch->window_high));
                    step_alpha = tz_interpolate(a8, weights);
                    u = ch->color_ramp ? tz_window(tz_interpolate(v, weights), ch->window_low,
                                                   ch->window_high)
                                       : 0.0f;
                } else {
                    u = tz_window(tz_interpolate(v, weights), ch->window_low, ch->window_high);
                    step_alpha = tz_lookup(table, ch->lut_size, u);
                }
                step_alpha = tz_lod_alpha(step_alpha, level); /* a coarser level's sample spans 2^tz_lod_shift(level) steps */
                if (modes[l] == TZ_MODE_MIP) {
                    if (step_alpha > 0.0f) mip_max[l] = fmax(mip_max[l], u);
                    continue;
                }

                const int shaded = params->shading && step_alpha > 0.0f && modes[l] == TZ_MODE_COMPOSITE; /* additive: unshaded */
                float grad[3] = {0.0f, 0.0f, 0.0f}; /* a homogeneous cell has none */
#if TZ_BRICK_CACHE
                if (shaded && !homogeneous) tz_physical_gradient(v, frac, resident ? inv_spacing0 : inv_spacing, grad);
#else
                if (shaded && !homogeneous) tz_physical_gradient(v, frac, inv_spacing, grad);
#endif
                tz_sample_rgb(params, ch, color_tables, u, shaded ? grad : 0, dir, rgb + 3 * l);
                if (modes[l] == TZ_MODE_ADDITIVE) {
                    for (int c = 0; c < 3; ++c) composite[3 * l + c] += rgb[3 * l + c] * step_alpha;
                    continue;
                }
                alpha[l] = step_alpha;
            }

            tz_composite_sample(TZ_CHANNELS, alpha, rgb, tau, composite, combined);

            int done = 1;
            for (int l = 0; l < TZ_CHANNELS; ++l) done &= tz_channel_done(modes[l], tau[l], mip_max[l], termination);
            if (done) break;
        }
    }
    if (any_other_mode) {
        for (int l = 0; l < TZ_CHANNELS; ++l)
            if (modes[l] == TZ_MODE_MIP) tz_mip_color(&params->channels[l], color_tables, mip_max[l], composite + 3 * l);
        tz_combine_modes(TZ_CHANNELS, modes, composite, iso_depth, combined);
    }
    const float coverage = tz_ray_coverage(TZ_CHANNELS, modes, tau, composite);

    const float background[3] = {params->background[0], params->background[1],
                                 params->background[2]};
    tz_composite_background(TZ_CHANNELS, background, tau, composite, combined);

    for (int l = 0; l < TZ_CHANNELS; ++l)
        for (int c = 0; c < 3; ++c)
            channel_images[(l * plane + pixel) * 3 + c] = composite[3 * l + c];
    for (int c = 0; c < 3; ++c) combined_image[pixel * 3 + c] = combined[c];
    if (pixel_count > 0) opacity_image[pixel] = coverage; /* did the ray meet material */
}
