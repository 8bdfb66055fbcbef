/* tinviz_shared.h — what the host, the scalar reference caster and the OpenCL kernels share.
 *
 * This header compiles as OpenCL C (1.2+) and as C++20. It holds
 *   1. the plain structs that cross the host/kernel boundary (fixed-width scalars, explicit
 *      padding, no float3/size_t/bool/enums; the host static_asserts their layout), and
 *   2. the maths the reference and the kernels must agree on, written once: ray–box
 *      intersection, trilinear interpolation (METHOD E3), its analytic gradient (E4),
 *      lookup-table classification, step-length opacity correction, Phong shading with the
 *      light at the eye, and per-sample compositing (E5, E6).
 * Section numbers E1…E9 refer to ../shared/METHOD.md.
 */
#ifndef TINVIZ_SHARED_H
#define TINVIZ_SHARED_H

#if defined(__OPENCL_C_VERSION__)
/* The host compiles the reference with -ffp-contract=off; OpenCL C contracts a·b + c into
 * fused multiply-adds by default. Off here too, so both casters round alike: an iso surface's
 * first crossing must not move by a step on a ray that grazes the value. */
#ifndef TZ_ALLOW_FP_CONTRACT /* developers' switch, to measure what fused multiply-adds would save */
#pragma OPENCL FP_CONTRACT OFF
#endif
#define TZ_GLOBAL __global
#define TZ_CONSTANT __constant
#define TZ_INLINE inline
typedef int tz_int32;
typedef uint tz_uint32;
#define tz_sqrt(x) sqrt(x)
#define tz_pow(x, y) pow(x, y)
#define tz_floor(x) floor(x)
#define tz_ceil(x) ceil(x)
#define tz_fabs(x) fabs(x)
#define tz_fmin(x, y) fmin(x, y)
#define tz_fmax(x, y) fmax(x, y)
#else
#include <cmath>
#include <cstdint>
#define TZ_GLOBAL
#define TZ_CONSTANT
#define TZ_INLINE inline
typedef std::int32_t tz_int32;
typedef std::uint32_t tz_uint32;
#define tz_sqrt(x) std::sqrt(x)
#define tz_pow(x, y) std::pow(x, y)
#define tz_floor(x) std::floor(x)
#define tz_ceil(x) std::ceil(x)
#define tz_fabs(x) std::fabs(x)
#define tz_fmin(x, y) std::fmin(x, y)
#define tz_fmax(x, y) std::fmax(x, y)
#endif

/* The most channels one render handles. The paper had three; its future work asks for more. */
#define TZ_MAX_CHANNELS 8

/* Classification order (TzRenderParams.classification). */
#define TZ_POST_CLASSIFICATION 0 /* interpolate the value, then classify (default) */
#define TZ_PRE_CLASSIFICATION 1  /* classify the 8 vertices, interpolate opacity (the paper) */

/* Render modes, per channel (TzChannelParams.mode): how a channel's samples make its image,
 * and how that image enters the combined one (tz_finish_ray; docs/render-modes.md).
 *   composite  front-to-back compositing of the classified samples (E5); combined per voxel (E6)
 *   mip        the largest windowed value among the samples the opacity table classifies as
 *              visible (the table is a gate), shown as the channel colour scaled by it;
 *              combined: the per-component maximum of the MIP channels
 *   additive   Σ colour · opacity over the samples, unshaded (fluorescence emits), no
 *              occlusion; combined: added
 *   iso        the first sample at or above iso_value, refined by bisection between it and
 *              the sample before, shaded; combined: the nearest iso channel's surface */
#define TZ_MODE_COMPOSITE 0
#define TZ_MODE_MIP 1
#define TZ_MODE_ADDITIVE 2
#define TZ_MODE_ISO 3
#define TZ_ISO_BISECTIONS 10 /* halvings of the step: the surface within step / 1024 */

/* Clipping: an axis-aligned crop box and up to this many planes (TzRenderParams). */
#define TZ_MAX_CLIP_PLANES 4

/* Level of detail (docs/level-of-detail.md): pyramid levels, level 0 the volume itself; level
 * l+1 halves x and y of level l (and z where z's spacing is not coarser). */
#define TZ_MAX_LOD_LEVELS 6
#define TZ_LOD_NEVER 0x40000000 /* a level's first sample index when the ray never reaches it */

/* ---------------------------------------------------------------------------------------
 * Structs crossing the host/kernel boundary. All members are 4-byte scalars; arrays of 4
 * keep vectors 16-byte aligned in every compiler's layout.
 * ------------------------------------------------------------------------------------- */

/* The perspective viewing pyramid, precomputed per frame (the paper's "ray template"):
 * the ray through continuous image position (px, py), px ∈ [0, width], py ∈ [0, height],
 * py downwards, has direction
 *   forward + (2·px/width − 1)·right + (1 − 2·py/height)·up
 * where right and up are already scaled by tan(fov/2)·aspect and tan(fov/2). */
typedef struct TzCamera {
    float eye[4];     /* µm, world space; [3] unused */
    float forward[4]; /* unit view direction */
    float right[4];   /* image +x half-extent at unit distance */
    float up[4];      /* image −y half-extent at unit distance (image rows go down) */
    tz_int32 width;
    tz_int32 height;
    tz_int32 pad0;
    tz_int32 pad1;
} TzCamera;

/* One channel's classification: a colour (constant, or a ramp over the window), a display
 * window over the data values, and a lookup table of opacities over that window. The table the casters read is already
 * corrected for the step length (tz_correct_opacity, applied per entry on the host), so no
 * sample pays for a pow(). */
typedef struct TzChannelParams {
    float color[3];       /* linear RGB in [0,1], when the colour is constant */
    tz_int32 color_ramp;  /* 1: colour from the colour table instead (RGB per table entry) */
    float window_low;     /* data value mapped to table entry 0 */
    float window_high;    /* data value mapped to the last table entry */
    tz_int32 lut_offset;  /* first entry of this channel's table in the shared table buffer */
    tz_int32 lut_size;    /* entries, >= 2 */
    tz_int32 mode;        /* TZ_MODE_* */
    float iso_value;      /* data value of the surface, for TZ_MODE_ISO */
    tz_int32 pad0;
    tz_int32 pad1;
} TzChannelParams;

typedef struct TzRenderParams {
    float background[4];        /* RGB seen where rays leave the volume (E7, E8) */
    float spacing_um[4];        /* voxel spacing x, y, z */
    tz_int32 size[4];           /* voxels x, y, z; [3] = channel count */
    float step_um;              /* fixed distance between samples along a ray */
    float opacity_unit_um;      /* path length the user's opacities refer to (informative) */
    float termination_tau;      /* stop when every channel's transmittance is below; 0 = off */
    tz_int32 classification;    /* TZ_POST_CLASSIFICATION or TZ_PRE_CLASSIFICATION */
    float ambient;              /* Phong coefficients; light is white, at the eye */
    float diffuse;
    float specular;
    tz_int32 shininess;         /* specular exponent, an integer: evaluated by squaring */
    tz_int32 shading;           /* 0 = unshaded (colour · opacity), 1 = Phong */
    tz_int32 jitter;            /* 1: each ray's first sample offset by tz_jitter(pixel) · step */
    tz_int32 clip_plane_count;  /* planes in use in clip_planes, 0..TZ_MAX_CLIP_PLANES */
    tz_int32 lod_levels;        /* pyramid levels a ray may use: 1 = level of detail off */
    /* Clipping (tz_clip_interval): samples outside the crop box [crop_min, crop_max] (µm), or
     * where n·p + d < 0 for a plane (n, d) = clip_planes[i], are empty. No crop: a box
     * around the whole volume. */
    float crop_min[4];
    float crop_max[4];
    float clip_planes[TZ_MAX_CLIP_PLANES][4];
    TzChannelParams channels[TZ_MAX_CHANNELS];
    /* Level of detail: level l starts where a pixel's footprint reaches 2^l · lod_scale_um,
     * lod_scale_um being the finest voxel spacing · 2^−bias (tz_lod_starts). */
    float lod_scale_um;
    /* The single-level kernels' level (raycast_packet.cl built with TZ_LOD=0): 0, or where
     * every sample of the frame lies on one coarser level L (its rays begin beyond L's start and
     * end before L + 1's, tz_lod_starts), L: the frame is cast from L's grid, every
     * 2^tz_lod_shift(L)-th sample index, with lod_levels = L + 1 for what the multi-level casters
     * would do. */
    tz_int32 frame_level;
    /* cos θ below which the specular term is 0 (tz_phong): below it, specular · cos θ^shininess
     * is under the smallest normal float. Subnormal floats cost x86 a microcode assist per
     * instruction (2–2.5 % of the frame); the term is invisible in any image. 0: none. */
    float specular_floor;
    tz_int32 pad5;
} TzRenderParams;

/* Where the accelerated casters find their encodings (METHOD §6): the bricked layout's
 * padded sizes and the offsets of its lookup tables G, H, I (E9) in one table buffer, the
 * cell grid of the distance field and homogeneous flags, and the distance field's unit. */
typedef struct TzGridParams {
    tz_int32 padded_size[4];  /* voxels per axis, multiples of the brick edge; [3] unused */
    tz_int32 table_offset[4]; /* first entry of G, H, I in the brick-table buffer; [3] unused */
    tz_int32 cells[4];        /* cells per axis (voxels − 1); [3] unused */
    float distance_unit_um;   /* a distance-field value D frees D · unit µm around its cell */
    tz_int32 brick_edge;
    /* Sample l of the voxel at bricked address a is voxels[a · voxel_stride + l ·
     * channel_stride]: interleaved (stride C, 1) or one plane per channel (1, padded count). */
    tz_int32 voxel_stride;
    tz_int32 channel_stride;
    /* One pyramid level of the buffers (the kernels get an array, one per level): its voxel
     * spacing, where its voxels start in the voxel buffer (samples) and where its cells start
     * in the distance field and channel masks (a multiple of 32: the homogeneous flags' word
     * is (cell_offset + cell) / 32). Level 0: the volume, offsets 0. Voxel offsets and the
     * samples addressed from them are unsigned: all levels' samples may number up to 2^32. */
    float spacing_um[4];
    tz_uint32 voxel_offset;
    tz_int32 cell_offset;
    /* Where the level's block summaries start (the packet kernel's, 2^TZ_SUMMARY_SHIFT cells a
     * block edge, blocks x fastest): 1 + the union of the block's channel masks where every
     * cell of it has distance 0, else 0 (the cells' own bytes tell); -1 for a level without
     * summaries. */
    tz_int32 summary_offset;
    tz_int32 pad1;
} TzGridParams;
#define TZ_SUMMARY_SHIFT 3 /* blocks of 8^3 cells */

/* The brick cache (raycast.cl built with TZ_BRICK_CACHE; docs/large-stacks.md): where the volume
 * does not fit the device, level 0 is read brick by brick from a fixed number of slots, and the
 * kernels' level 0 (a coarser pyramid level that fits) stands in where a brick is not resident.
 * A brick is edge^3 of level 0's cells; its slot holds the (edge + 1)^3 vertices of those cells,
 * channels interleaved, so that a cell's eight vertices are always in one slot. */
#define TZ_NOT_RESIDENT 0xffffffffu /* a page table entry: the brick has no slot */
/* Cells per brick edge, fixed so that the kernel's per-sample brick of a cell is a shift. */
#define TZ_CACHE_BRICK_EDGE 16
#define TZ_CACHE_SLOT_EDGE (TZ_CACHE_BRICK_EDGE + 1) /* vertices per slot edge */
typedef struct TzBrickCacheParams {
    tz_int32 bricks[4];    /* bricks per axis over level 0's cells; [3] unused */
    tz_int32 cells[4];     /* level 0's cells per axis; [3] unused */
    float spacing_um[4];   /* level 0's voxel spacing */
    tz_int32 slot_samples; /* samples per slot: TZ_CACHE_SLOT_EDGE^3 · channels */
    tz_int32 pad0;
    tz_int32 pad1;
    tz_int32 pad2;
} TzBrickCacheParams;

#if defined(__OPENCL_C_VERSION__)
/* The ray casting kernels' arguments, the same for both (raycast.cl, raycast_packet.cl) so that
 * the host drives them alike; the brick cache's follow where a kernel is built with
 * TZ_BRICK_CACHE. TZ_SAMPLE_T is the including kernel's. */
#define TZ_RAYCAST_ARGUMENTS                                                                         \
    global const TZ_SAMPLE_T *voxels, global const uint *brick_tables, global const float *tables,   \
        global const float *color_tables, global const uchar *distance_field,                        \
        global const uchar *channel_masks, global const uint *homogeneous_flags,                     \
        constant TzRenderParams *params, constant TzGridParams *grid, const TzCamera camera,          \
        const uint accelerations, global float *channel_images, global float *combined_image,        \
        global const uint *pixel_list, const int pixel_count, global float *opacity_image
#define TZ_BRICK_CACHE_ARGUMENTS                                                                     \
    global const TZ_SAMPLE_T *cache_voxels, global const uint *page_table, global const uchar *brick_masks, \
        global uchar *wanted_bricks, constant TzBrickCacheParams *cache
#endif

/* Accelerations, each switchable for testing (the kernels' `accelerations` argument). */
#define TZ_SKIP_EMPTY_SPACE 1u     /* jump the distance field's free radius; skip channels
                                      * that are transparent in the whole cell */
#define TZ_HOMOGENEOUS_CELLS 2u    /* no interpolation or gradient in homogeneous cells */
#define TZ_EARLY_TERMINATION 4u    /* honour TzRenderParams.termination_tau */

/* ---------------------------------------------------------------------------------------
 * Shared maths.
 * ------------------------------------------------------------------------------------- */

/* The unit direction of the ray through continuous image position (px, py) (see TzCamera);
 * pixel (i, j) is sampled at its centre (i + 0.5, j + 0.5). */
TZ_INLINE void tz_ray_direction(const TzCamera* camera, float px, float py, float dir[3]) {
    const float sx = 2.0f * px / (float)camera->width - 1.0f;
    const float sy = 1.0f - 2.0f * py / (float)camera->height;
    float len2 = 0.0f;
    for (int a = 0; a < 3; ++a) {
        dir[a] = camera->forward[a] + sx * camera->right[a] + sy * camera->up[a];
        len2 += dir[a] * dir[a];
    }
    const float inv_len = 1.0f / tz_sqrt(len2);
    for (int a = 0; a < 3; ++a) dir[a] *= inv_len;
}

/* Jittered sampling: a per-pixel offset in [0, 1) of the step for each ray's first sample, so
 * that neighbouring rays do not all sample at the same depth behind the box's faces (which
 * shows as concentric "wood-grain" rings on smooth surfaces). A deterministic integer hash of
 * the pixel (a lowbias32-style mix), so frames are reproducible, a resumed animation is
 * pixel-identical, and both casters compute the same offset bit for bit. */
TZ_INLINE float tz_jitter(tz_int32 x, tz_int32 y) {
    tz_uint32 h = (tz_uint32)x * 0x8da6b343u + (tz_uint32)y * 0xd8163841u + 0x9e3779b9u;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return (float)(h >> 8) * (1.0f / 16777216.0f);  /* 24 bits: exact in float, < 1 */
}

/* Ray against the box [0, box_max] (the box spanned by the voxel centres). On a hit returns
 * 1 and the parametric interval [t_enter, t_exit]; t_enter may be negative when the eye is
 * inside the box, and callers clamp it to 0 so that sampling starts at the eye. */
TZ_INLINE int tz_intersect_slabs(const float origin[3], const float dir[3], const float box_min[3],
                                 const float box_max[3], float* t_enter, float* t_exit) {
    float t0 = -1e30f;
    float t1 = 1e30f;
    for (int a = 0; a < 3; ++a) {
        if (dir[a] == 0.0f) {
            /* Parallel to this slab: inside it or a miss. */
            if (origin[a] < box_min[a] || origin[a] > box_max[a]) return 0;
            continue;
        }
        const float inv = 1.0f / dir[a];
        float ta = (box_min[a] - origin[a]) * inv;
        float tb = (box_max[a] - origin[a]) * inv;
        if (ta > tb) {
            const float swap = ta;
            ta = tb;
            tb = swap;
        }
        t0 = tz_fmax(t0, ta);
        t1 = tz_fmin(t1, tb);
    }
    *t_enter = t0;
    *t_exit = t1;
    return t0 <= t1 ? 1 : 0;
}

TZ_INLINE int tz_intersect_box(const float origin[3], const float dir[3], const float box_max[3],
                               float* t_enter, float* t_exit) {
    const float box_min[3] = {0.0f, 0.0f, 0.0f};
    return tz_intersect_slabs(origin, dir, box_min, box_max, t_enter, t_exit);
}

/* Clipping as a narrower ray interval: a crop box and half-spaces are convex, so what the ray
 * keeps of them is one interval, [t_low, t_high]. Returns 0 when the ray keeps nothing.
 * planes: plane_count × (n, d), kept where n·p + d >= 0. */
TZ_INLINE int tz_clip_interval(const float origin[3], const float dir[3], const float crop_min[3],
                               const float crop_max[3], const float* planes, tz_int32 plane_count,
                               float* t_low, float* t_high) {
    if (!tz_intersect_slabs(origin, dir, crop_min, crop_max, t_low, t_high)) return 0;
    for (tz_int32 i = 0; i < plane_count; ++i) {
        const float* q = planes + 4 * i;
        const float at_origin = q[0] * origin[0] + q[1] * origin[1] + q[2] * origin[2] + q[3];
        const float rate = q[0] * dir[0] + q[1] * dir[1] + q[2] * dir[2];
        if (rate == 0.0f) {
            if (at_origin < 0.0f) return 0; /* parallel, on the removed side */
            continue;
        }
        const float t_plane = -at_origin / rate;
        if (rate > 0.0f) *t_low = tz_fmax(*t_low, t_plane);
        else *t_high = tz_fmin(*t_high, t_plane);
    }
    return *t_low <= *t_high ? 1 : 0;
}

/* The first sample of a ray (samples at t_start + k·step) that lies at or beyond t_low: clipping
 * removes samples without moving the others, so a plane sweeping through the volume does not
 * shift the sampling phase of what it leaves. */
TZ_INLINE tz_int32 tz_first_sample(float t_start, float t_low, float step) {
    if (!(t_low > t_start)) return 0;
    return (tz_int32)tz_ceil((t_low - t_start) / step);
}

/* The ray in grid coordinates (voxel (i,j,k) at (i,j,k)): computed once per ray, so that a
 * sample's grid position og + t·dg costs no division. */
TZ_INLINE void tz_grid_ray(const float origin[3], const float dir[3], const float spacing[3],
                           float og[3], float dg[3]) {
    for (int a = 0; a < 3; ++a) {
        og[a] = origin[a] / spacing[a];
        dg[a] = dir[a] / spacing[a];
    }
}

/* The cell holding the sample at parameter t and the local coordinates in it, both clamped
 * to the volume (samples on the far faces belong to the last cell). Truncation equals floor
 * here: a negative grid coordinate (rounding at the near faces) is clamped to cell 0 either
 * way, and truncation is much cheaper in OpenCL C. */
TZ_INLINE void tz_locate(const float og[3], const float dg[3], float t, const tz_int32 last_cell[3],
                         tz_int32 cell[3], float frac[3]) {
    for (int a = 0; a < 3; ++a) {
        const float g = og[a] + t * dg[a];
        tz_int32 c = (tz_int32)g;
        c = c < 0 ? 0 : (c > last_cell[a] ? last_cell[a] : c);
        cell[a] = c;
        frac[a] = tz_fmin(tz_fmax(g - (float)c, 0.0f), 1.0f);
    }
}

/* E3's eight weights for local coordinates (x, y, z) ∈ [0,1]^3, in the paper's vertex labels
 * v0=(0,0,0) v1=(1,0,0) v2=(0,1,0) v3=(0,0,1) v4=(1,0,1) v5=(0,1,1) v6=(1,1,0) v7=(1,1,1).
 * Computed once per sample and shared by all channels (METHOD §5). */
TZ_INLINE void tz_trilinear_weights(float x, float y, float z, float w[8]) {
    const float ix = 1.0f - x;
    const float iy = 1.0f - y;
    const float iz = 1.0f - z;
    const float ixiy = ix * iy, xiy = x * iy, ixy = ix * y, xy = x * y;
    w[0] = ixiy * iz;
    w[1] = xiy * iz;
    w[2] = ixy * iz;
    w[3] = ixiy * z;
    w[4] = xiy * z;
    w[5] = ixy * z;
    w[6] = xy * iz;
    w[7] = xy * z;
}

/* E3: F = Σ v_n · w_n. */
TZ_INLINE float tz_interpolate(const float v[8], const float w[8]) {
    return v[0] * w[0] + v[1] * w[1] + v[2] * w[2] + v[3] * w[3] + v[4] * w[4] + v[5] * w[5] +
           v[6] * w[6] + v[7] * w[7];
}

/* E3 in one call, for code that interpolates a single field. */
TZ_INLINE float tz_trilinear(const float v[8], float x, float y, float z) {
    float w[8];
    tz_trilinear_weights(x, y, z, w);
    return tz_interpolate(v, w);
}

/* E4: the analytic gradient of E3, in cell units (value change per cell edge). */
TZ_INLINE void tz_trilinear_gradient(const float v[8], float x, float y, float z, float g[3]) {
    g[0] = (1.0f - y) * (v[1] - v[0] + z * (v[4] - v[3] + v[0] - v[1])) +
           y * (v[6] - v[2] + z * (v[7] - v[5] + v[2] - v[6]));
    g[1] = (1.0f - x) * (v[2] - v[0] + z * (v[5] - v[3] + v[0] - v[2])) +
           x * (v[6] - v[1] + z * (v[7] - v[4] + v[1] - v[6]));
    g[2] = (1.0f - x) * (v[3] - v[0] + y * (v[5] - v[2] + v[0] - v[3])) +
           x * (v[4] - v[1] + y * (v[7] - v[6] + v[1] - v[4]));
}

/* E4 converted to physical units (value change per µm): the normal's direction needs the
 * anisotropic spacing. */
TZ_INLINE void tz_physical_gradient(const float v[8], const float frac[3], const float inv_spacing[3],
                                    float g[3]) {
    tz_trilinear_gradient(v, frac[0], frac[1], frac[2], g);
    for (int a = 0; a < 3; ++a) g[a] *= inv_spacing[a];
}

/* Position of a data value across a channel's display window, clamped to [0, 1]. */
TZ_INLINE float tz_window(float value, float low, float high) {
    const float u = (value - low) / (high - low);
    return tz_fmin(tz_fmax(u, 0.0f), 1.0f);
}

/* Classification: the table is sampled at u = i/(n−1) and read with linear interpolation
 * between entries, so 8-bit tables (256 entries over the window) and coarser 16-bit tables
 * are both exact at their nodes and continuous between them. */
TZ_INLINE float tz_lookup(TZ_GLOBAL const float* table, tz_int32 size, float u) {
    const float f = u * (float)(size - 1);
    tz_int32 i = (tz_int32)f; /* u >= 0 (tz_window clamps), so truncation is floor */
    if (i > size - 2) i = size - 2;
    if (i < 0) i = 0;
    const float w = f - (float)i;
    return table[i] * (1.0f - w) + table[i + 1] * w;
}

/* A colour ramp: RGB triples per table node, read like tz_lookup. */
TZ_INLINE void tz_lookup_color(TZ_GLOBAL const float* table, tz_int32 size, float u, float rgb[3]) {
    const float f = u * (float)(size - 1);
    tz_int32 i = (tz_int32)f;
    if (i > size - 2) i = size - 2;
    if (i < 0) i = 0;
    const float w = f - (float)i;
    for (int c = 0; c < 3; ++c) rgb[c] = table[3 * i + c] * (1.0f - w) + table[3 * (i + 1) + c] * w;
}

/* A channel's colour at window position u: its one colour, or its ramp's (tz_lookup_color). */
TZ_INLINE void tz_channel_color(TZ_CONSTANT const TzChannelParams* ch, TZ_GLOBAL const float* color_tables, float u,
                                float color[3]) {
    for (int c = 0; c < 3; ++c) color[c] = ch->color[c];
    if (ch->color_ramp) tz_lookup_color(color_tables + 3 * ch->lut_offset, ch->lut_size, u, color);
}

/* A MIP channel's foreground: its colour at the maximum, scaled by it. */
TZ_INLINE void tz_mip_color(TZ_CONSTANT const TzChannelParams* ch, TZ_GLOBAL const float* color_tables, float mip_max,
                            float rgb[3]) {
    float color[3];
    tz_channel_color(ch, color_tables, mip_max, color);
    for (int c = 0; c < 3; ++c) rgb[c] = color[c] * mip_max;
}

/* Opacity correction for the step: an opacity a given for a path of opacity_unit_um lets a
 * step of step_um transmit (1 − a)^(step/unit). Applied to table entries on the host. */
TZ_INLINE float tz_correct_opacity(float a, float step_over_unit) {
    if (a <= 0.0f) return 0.0f;
    if (a >= 1.0f) return 1.0f;
    return 1.0f - tz_pow(1.0f - a, step_over_unit);
}

/* Level of detail (docs/level-of-detail.md). A pixel's footprint at distance t along its ray is
 * t·θ, θ the angular size of a pixel (at the image centre, from the camera's field of view).
 * Level l (voxel spacing 2^l × level 0's along x, y) is used from where the footprint reaches
 * 2^l · lod_scale_um, with 2^s × level 0's step, s = tz_lod_shift(l). Samples keep level 0's
 * positions t_start + k·step: level l takes the k that are multiples of 2^s, from K[l], the
 * first such k at or beyond its distance and at or after K[l−1]. A ray whose first sample
 * k_first already lies at or beyond the start of levels 1..L begins on level L: K[0] = … = K[L]
 * = k_first rounded up to a multiple of 2^tz_lod_shift(L) (at most one level-L step later), so
 * that a frame whose rays all begin beyond level L's start and never reach level L + 1 is level
 * L's samples alone (the single-level kernel casts it, TzRenderParams.frame_level). Casters
 * start at K[0]. So each sample stands for exactly the distance to the next, and a ray's
 * samples (the set S) depend on the ray alone, not on what a caster skips. */
/* The stride of level l's samples, as a power of two of level 0's step. Level 0 is sampled at
 * the scene's step (half the finest spacing by default: the data's own rate, where a pixel is
 * smaller than a voxel). A coarser level is used only where a pixel's footprint is at least the
 * level's voxel (at bias 0), so it is sampled at its own voxel spacing, 2^(l+1) steps: as many
 * samples along the ray per footprint (1 to 2) as the image has across it, half of what half
 * the level's spacing took. Measured against a 4×4-supersampled frame of the 1024²×100 phantom
 * at 512², this costs 0.6 of 255 in mean error for 0.42–0.48× the frame (docs/level-of-detail.md).
 * Strides grow with the level, so every level's samples are samples of the finer levels' rate:
 * a ray moving to a coarser level lands on its first sample. */
TZ_INLINE tz_int32 tz_lod_shift(tz_int32 level) {
    return level > 0 ? level + 1 : 0;
}

TZ_INLINE float tz_pixel_angle(const TzCamera* camera) {
    const float up2 = camera->up[0] * camera->up[0] + camera->up[1] * camera->up[1] + camera->up[2] * camera->up[2];
    return 2.0f * tz_sqrt(up2) / (float)camera->height;
}

TZ_INLINE void tz_lod_starts(tz_int32 levels, float lod_scale_um, float theta, float t_start, float step,
                             tz_int32 k_first, tz_int32 K[TZ_MAX_LOD_LEVELS]) {
    K[0] = k_first;
    tz_int32 first_level = 0; /* the coarsest level starting at or before k_first */
    for (tz_int32 l = 1; l < TZ_MAX_LOD_LEVELS; ++l) {
        if (l >= levels || K[l - 1] >= TZ_LOD_NEVER) {
            K[l] = TZ_LOD_NEVER;
            continue;
        }
        const float t_l = lod_scale_um * (float)(1 << l) / theta;
        const float n = tz_ceil((t_l - t_start) / step);
        tz_int32 k = K[l - 1];
        if (!(n < 1e9f)) {
            k = TZ_LOD_NEVER; /* also NaN */
        } else {
            if (n > (float)k) k = (tz_int32)n;
            if (first_level == l - 1 && n <= (float)k_first) first_level = l;
        }
        const tz_int32 stride = 1 << tz_lod_shift(l);
        if (k < TZ_LOD_NEVER) k = (k + stride - 1) & ~(stride - 1);
        K[l] = k;
    }
    /* The ray begins on its first level: the finer levels it starts beyond take no sample. */
    for (tz_int32 l = 0; l < first_level; ++l) K[l] = K[first_level];
}

/* The level of sample index k (an element of S). */
TZ_INLINE tz_int32 tz_lod_level(const tz_int32 K[TZ_MAX_LOD_LEVELS], tz_int32 levels, tz_int32 k) {
    tz_int32 l = 0;
    while (l + 1 < levels && k >= K[l + 1]) ++l;
    return l;
}

/* The first element of S at or after index k (after a jump over empty space). */
TZ_INLINE tz_int32 tz_lod_next(const tz_int32 K[TZ_MAX_LOD_LEVELS], tz_int32 levels, tz_int32 k) {
    tz_int32 l = tz_lod_level(K, levels, k);
    for (;;) {
        const tz_int32 m = (1 << tz_lod_shift(l)) - 1;
        k = (k + m) & ~m;
        if (l + 1 < levels && k >= K[l + 1]) ++l;
        else return k;
    }
}

/* Where a jump over empty space from sample k (level `level`) over `jump` of its samples lands:
 * the first element of S past them, but not past the next level's start — a coarser level's
 * cells reach further (its reductions spread material), so the level's own distance field
 * vouches for its own samples only. */
TZ_INLINE tz_int32 tz_lod_jump(const tz_int32 K[TZ_MAX_LOD_LEVELS], tz_int32 levels, tz_int32 level, tz_int32 k,
                               tz_int32 jump) {
    tz_int32 landing = k + ((1 + jump) << tz_lod_shift(level));
    if (level + 1 < levels && landing > K[level + 1]) landing = K[level + 1];
    return tz_lod_next(K, levels, landing);
}

/* The distance from the element k of S back to the one before it (iso surfaces bisect it):
 * the step of k's level, or of a finer one where k is its level's first sample. */
TZ_INLINE float tz_lod_step_before(const tz_int32 K[TZ_MAX_LOD_LEVELS], tz_int32 levels, tz_int32 k, float step) {
    tz_int32 l = tz_lod_level(K, levels, k);
    while (l > 0 && K[l] >= k) --l;
    return step * (float)(1 << tz_lod_shift(l));
}

/* Opacity for a sample of level `level`, standing for 2^s steps (s = tz_lod_shift(level)), from
 * the table's per-step opacity a: 1 − (1 − a)^(2^s), by s squarings. */
TZ_INLINE float tz_lod_alpha(float a, tz_int32 level) {
    const tz_int32 squarings = tz_lod_shift(level);
    if (squarings == 0) return a;
    float transmit = 1.0f - a;
    for (tz_int32 i = 0; i < squarings; ++i) transmit *= transmit;
    return 1.0f - transmit;
}

/* Phong with one white point light at the eye (the "miner's lamp"): light, view and half
 * vectors all equal −dir, so the diffuse and specular terms both depend on |n·dir| only.
 * The test is two-sided because in fluorescence data a surface is seen from either side.
 * grad_um is the gradient in physical units; a zero gradient (a homogeneous region) has no
 * normal: it gets the full diffuse light (uniform interiors are not darkened) but no
 * highlight, which belongs to surfaces.
 * Returns the factor applied to the channel colour, and the additive white specular term. */
TZ_INLINE float tz_pow_int(float x, tz_int32 n) {
    /* x^n by repeated squaring: exact to a few ulp, and far cheaper than pow() per sample. The
     * square after the last bit is not taken: unused, it could only underflow. */
    float result = 1.0f;
    while (n > 0) {
        if (n & 1) result *= x;
        n >>= 1;
        if (n > 0) x *= x;
    }
    return result;
}

TZ_INLINE void tz_phong(const float grad_um[3], const float dir[3], float ambient, float diffuse,
                        float specular, tz_int32 shininess, float specular_floor, float* colour_factor,
                        float* specular_term) {
    const float len2 = grad_um[0] * grad_um[0] + grad_um[1] * grad_um[1] + grad_um[2] * grad_um[2];
    if (!(len2 > 1e-20f)) {
        *colour_factor = ambient + diffuse;
        *specular_term = 0.0f; /* highlights belong to surfaces */
        return;
    }
    const float inv_len = 1.0f / tz_sqrt(len2);
    float cos_theta =
        tz_fabs((grad_um[0] * dir[0] + grad_um[1] * dir[1] + grad_um[2] * dir[2]) * inv_len);
    cos_theta = tz_fmin(cos_theta, 1.0f);
    *colour_factor = ambient + diffuse * cos_theta;
    /* Below the floor the term would be subnormal (TzRenderParams.specular_floor). */
    *specular_term = cos_theta < specular_floor ? 0.0f : specular * tz_pow_int(cos_theta, shininess);
}

/* A sample's colour (E5's C): the channel's colour at window position u, lit by tz_phong from
 * the physical gradient grad_um, or unlit where grad_um is 0 (shading off, additive channels).
 * One definition for the reference and the one-ray kernel (the packet kernel is its vector form). */
TZ_INLINE void tz_sample_rgb(TZ_CONSTANT const TzRenderParams* params, TZ_CONSTANT const TzChannelParams* ch,
                             TZ_GLOBAL const float* color_tables, float u, const float* grad_um, const float dir[3],
                             float rgb[3]) {
    float factor = 1.0f, spec = 0.0f;
    if (grad_um)
        tz_phong(grad_um, dir, params->ambient, params->diffuse, params->specular, params->shininess,
                 params->specular_floor, &factor, &spec);
    float color[3];
    tz_channel_color(ch, color_tables, u, color);
    for (int c = 0; c < 3; ++c) rgb[c] = color[c] * factor + spec;
}

/* Per-sample compositing of all channels (E5, E6), front to back.
 * alpha[l]: step-corrected opacity of channel l at the sample; rgb[l*3..]: its (shaded)
 * colour; tau[l]: its transmittance so far; composite[l*3..]: its image so far.
 * Intensity[l] = rgb[l]·alpha[l] (E5). The combined image is merged at voxel level (E6) with
 *   Percentage[l] = alpha[l] / Σ_m alpha[m],
 * channel l's share of the classified material (opacity) at this sample; where nothing is
 * classified the sample adds nothing. With one channel the combined image equals the
 * channel's image. */
TZ_INLINE void tz_composite_sample(tz_int32 channel_count, const float alpha[TZ_MAX_CHANNELS],
                                   const float rgb[3 * TZ_MAX_CHANNELS],
                                   float tau[TZ_MAX_CHANNELS],
                                   float composite[3 * TZ_MAX_CHANNELS], float combined[3]) {
    float alpha_sum = 0.0f;
    for (tz_int32 l = 0; l < channel_count; ++l) alpha_sum += alpha[l];
    if (alpha_sum <= 0.0f) return;
    const float inv_sum = 1.0f / alpha_sum;
    for (tz_int32 l = 0; l < channel_count; ++l) {
        if (alpha[l] <= 0.0f) continue;
        const float weight = alpha[l] * tau[l];
        const float percentage = alpha[l] * inv_sum;
        for (int c = 0; c < 3; ++c) {
            const float contribution = rgb[3 * l + c] * weight;
            composite[3 * l + c] += contribution;
            combined[c] += contribution * percentage;
        }
        tau[l] *= 1.0f - alpha[l];
    }
}

/* E7, E8: where the ray leaves the volume it meets the background. */
TZ_INLINE void tz_composite_background(tz_int32 channel_count, const float background[3],
                                       const float tau[TZ_MAX_CHANNELS],
                                       float composite[3 * TZ_MAX_CHANNELS], float combined[3]) {
    float min_tau = 1.0f;
    for (tz_int32 l = 0; l < channel_count; ++l) {
        min_tau = tz_fmin(min_tau, tau[l]);
        for (int c = 0; c < 3; ++c) composite[3 * l + c] += background[c] * tau[l];
    }
    for (int c = 0; c < 3; ++c) combined[c] += background[c] * min_tau;
}

/* After a ray's last sample, for frames with channels in other modes than composite: what the
 * modes left per channel becomes the combined image (composite channels are already in it,
 * merged per voxel). composite[l] holds each channel's foreground: the composited colour, the
 * additive sum, the MIP colour (set by the caster), or the iso surface's shaded colour, whose
 * ray parameter is iso_depth[l] (a huge value where the ray met no surface). The background
 * follows (tz_composite_background): iso channels that met a surface have tau 0, MIP and
 * additive channels keep tau 1 (they do not occlude). */
TZ_INLINE void tz_combine_modes(tz_int32 channel_count, const tz_int32 modes[TZ_MAX_CHANNELS],
                                const float composite[3 * TZ_MAX_CHANNELS],
                                const float iso_depth[TZ_MAX_CHANNELS], float combined[3]) {
    float brightest[3] = {0.0f, 0.0f, 0.0f};
    tz_int32 nearest = -1;
    for (tz_int32 l = 0; l < channel_count; ++l) {
        if (modes[l] == TZ_MODE_ADDITIVE) {
            for (int c = 0; c < 3; ++c) combined[c] += composite[3 * l + c];
        } else if (modes[l] == TZ_MODE_MIP) {
            for (int c = 0; c < 3; ++c) brightest[c] = tz_fmax(brightest[c], composite[3 * l + c]);
        } else if (modes[l] == TZ_MODE_ISO && iso_depth[l] < 1e29f &&
                   (nearest < 0 || iso_depth[l] < iso_depth[nearest])) {
            nearest = l;
        }
    }
    for (int c = 0; c < 3; ++c) combined[c] += brightest[c] + (nearest >= 0 ? composite[3 * nearest + c] : 0.0f);
}

/* Did the ray meet material (adaptive sampling's edge test, > 0 when it did): 1 − the least
 * transmittance, or the brightest foreground component of a MIP or additive channel (they
 * keep tau 1). Called before the background is added. */
TZ_INLINE float tz_ray_coverage(tz_int32 channel_count, const tz_int32 modes[TZ_MAX_CHANNELS],
                                const float tau[TZ_MAX_CHANNELS], const float composite[3 * TZ_MAX_CHANNELS]) {
    float coverage = 0.0f;
    for (tz_int32 l = 0; l < channel_count; ++l) {
        coverage = tz_fmax(coverage, 1.0f - tau[l]);
        if (modes[l] == TZ_MODE_MIP || modes[l] == TZ_MODE_ADDITIVE)
            for (int c = 0; c < 3; ++c) coverage = tz_fmax(coverage, composite[3 * l + c]);
    }
    return coverage;
}

/* Is channel l finished with the ray: no later sample can change its image. */
TZ_INLINE int tz_channel_done(tz_int32 mode, float tau, float mip_max, float termination_tau) {
    if (mode == TZ_MODE_COMPOSITE) return termination_tau > 0.0f && tau < termination_tau;
    if (mode == TZ_MODE_ISO) return tau == 0.0f; /* met its surface */
    if (mode == TZ_MODE_MIP) return mip_max >= 1.0f; /* the window's top */
    return 0; /* additive: every sample adds */
}

#if defined(__OPENCL_C_VERSION__) && defined(TZ_SAMPLE_T)
/* The kernels' read of one channel at any ray parameter, for the iso surfaces' bisection (the
 * sample loop reads cells through its per-cell cache instead). Bricked addressing, E9. */
inline float tz_value_at(global const TZ_SAMPLE_T* voxels, global const uint* G, global const uint* H,
                         global const uint* I, int voxel_stride, int channel_stride, int l, const float og[3],
                         const float dg[3], float t, const int last_cell[3], float v[8], float frac[3]) {
    int cell[3];
    tz_locate(og, dg, t, last_cell, cell, frac);
    const uint g0 = G[cell[0]], g1 = G[cell[0] + 1];
    const uint h0 = H[cell[1]], h1 = H[cell[1] + 1];
    const uint i0 = I[cell[2]], i1 = I[cell[2] + 1];
    const uint address[8] = {g0 + h0 + i0, g1 + h0 + i0, g0 + h1 + i0, g0 + h0 + i1,
                             g1 + h0 + i1, g0 + h1 + i1, g1 + h1 + i0, g1 + h1 + i1};
    for (int n = 0; n < 8; ++n) v[n] = (float)voxels[address[n] * (uint)voxel_stride + (uint)(l * channel_stride)];
    return tz_trilinear(v, frac[0], frac[1], frac[2]);
}

/* Channel l's iso surface, met by the sample at t (at or above the value): bisected between
 * the sample before and t unless t is the ray's first sample, then shaded there. Returns the
 * surface's ray parameter; rgb gets its colour. As castReferenceRay. */
inline float tz_iso_surface(global const TZ_SAMPLE_T* voxels, global const uint* G, global const uint* H,
                            global const uint* I, int voxel_stride, int channel_stride, int l,
                            constant TzRenderParams* params, global const float* color_tables,
                            const float og[3], const float dg[3], const float dir[3], float t, int bisect,
                            float step_before, const int last_cell[3], const float inv_spacing[3], float rgb[3]) {
    constant const TzChannelParams* ch = &params->channels[l];
    float lo = t - step_before, hi = t, v[8], frac[3];
    if (bisect)
        for (int i = 0; i < TZ_ISO_BISECTIONS; ++i) {
            const float mid = 0.5f * (lo + hi);
            if (tz_value_at(voxels, G, H, I, voxel_stride, channel_stride, l, og, dg, mid, last_cell, v, frac) >=
                ch->iso_value)
                hi = mid;
            else
                lo = mid;
        }
    tz_value_at(voxels, G, H, I, voxel_stride, channel_stride, l, og, dg, hi, last_cell, v, frac);
    float g[3];
    if (params->shading) tz_physical_gradient(v, frac, inv_spacing, g);
    tz_sample_rgb(params, ch, color_tables, tz_window(ch->iso_value, ch->window_low, ch->window_high),
                  params->shading ? g : 0, dir, rgb);
    return hi;
}
#endif

#ifdef __cplusplus
#include <bit>
#include <cstddef>
#include <limits>
/* TzRenderParams.specular_floor for a scene's Phong coefficients: the smallest cos θ in [0, 1]
 * whose specular · tz_pow_int(cos θ, shininess), and tz_pow_int itself, are normal floats (at
 * least FLT_MIN); 2 where none is (no highlight is ever that bright: specular 0). Both grow
 * with cos θ (each rounded product of factors in [0, 1] does), so a bisection over the floats'
 * bit patterns finds it, and above it no product of tz_pow_int is subnormal (each is at least
 * the final one; the unused square after the last bit is not taken). */
inline float tz_specular_floor(float specular, tz_int32 shininess) {
    const auto normal = [&](float x) {
        const float power = tz_pow_int(x, shininess);
        const float smallest = std::numeric_limits<float>::min();
        return power >= smallest && specular * power >= smallest;
    };
    if (!normal(1.0f)) return 2.0f;
    if (normal(0.0f)) return 0.0f;
    std::uint32_t lo = 0, hi = std::bit_cast<std::uint32_t>(1.0f);  // lo is not normal, hi is
    while (hi - lo > 1) {
        const std::uint32_t mid = lo + (hi - lo) / 2;
        if (normal(std::bit_cast<float>(mid))) hi = mid;
        else lo = mid;
    }
    return std::bit_cast<float>(hi);
}

static_assert(sizeof(TzCamera) == 80, "TzCamera layout must match the OpenCL side");
static_assert(sizeof(TzChannelParams) == 48, "TzChannelParams layout must match");
static_assert(offsetof(TzChannelParams, mode) == 32, "TzChannelParams layout must match");
static_assert(offsetof(TzChannelParams, lut_offset) == 24, "TzChannelParams layout must match");
static_assert(offsetof(TzRenderParams, step_um) == 48, "TzRenderParams layout must match");
static_assert(offsetof(TzRenderParams, crop_min) == 96, "TzRenderParams layout must match");
static_assert(offsetof(TzRenderParams, clip_planes) == 128, "TzRenderParams layout must match");
static_assert(offsetof(TzRenderParams, channels) == 192, "TzRenderParams layout must match");
static_assert(offsetof(TzRenderParams, lod_scale_um) == 192 + 48 * TZ_MAX_CHANNELS, "TzRenderParams layout");
static_assert(sizeof(TzRenderParams) == 192 + 48 * TZ_MAX_CHANNELS + 16, "TzRenderParams layout");
static_assert(sizeof(TzGridParams) == 96, "TzGridParams layout must match");
static_assert(sizeof(TzBrickCacheParams) == 64, "TzBrickCacheParams layout must match");
static_assert(offsetof(TzGridParams, spacing_um) == 64, "TzGridParams layout must match");
static_assert(offsetof(TzGridParams, distance_unit_um) == 48, "TzGridParams layout must match");
#endif

#endif /* TINVIZ_SHARED_H */
