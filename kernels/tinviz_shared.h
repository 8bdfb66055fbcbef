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
#define TZ_GLOBAL __global
#define TZ_INLINE inline
typedef int tz_int32;
typedef uint tz_uint32;
#define tz_sqrt(x) sqrt(x)
#define tz_pow(x, y) pow(x, y)
#define tz_floor(x) floor(x)
#define tz_fabs(x) fabs(x)
#define tz_fmin(x, y) fmin(x, y)
#define tz_fmax(x, y) fmax(x, y)
#else
#include <cmath>
#include <cstdint>
#define TZ_GLOBAL
#define TZ_INLINE inline
typedef std::int32_t tz_int32;
typedef std::uint32_t tz_uint32;
#define tz_sqrt(x) std::sqrt(x)
#define tz_pow(x, y) std::pow(x, y)
#define tz_floor(x) std::floor(x)
#define tz_fabs(x) std::fabs(x)
#define tz_fmin(x, y) std::fmin(x, y)
#define tz_fmax(x, y) std::fmax(x, y)
#endif

/* The most channels one render handles. The paper had three; its future work asks for more. */
#define TZ_MAX_CHANNELS 8

/* Classification order (TzRenderParams.classification). */
#define TZ_POST_CLASSIFICATION 0 /* interpolate the value, then classify (default) */
#define TZ_PRE_CLASSIFICATION 1  /* classify the 8 vertices, interpolate opacity (the paper) */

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
    tz_int32 pad1;
    tz_int32 pad2;
    TzChannelParams channels[TZ_MAX_CHANNELS];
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
} TzGridParams;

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
TZ_INLINE int tz_intersect_box(const float origin[3], const float dir[3], const float box_max[3],
                               float* t_enter, float* t_exit) {
    float t0 = -1e30f;
    float t1 = 1e30f;
    for (int a = 0; a < 3; ++a) {
        if (dir[a] == 0.0f) {
            /* Parallel to this slab: inside it or a miss. */
            if (origin[a] < 0.0f || origin[a] > box_max[a]) return 0;
            continue;
        }
        const float inv = 1.0f / dir[a];
        float ta = (0.0f - origin[a]) * inv;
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

/* Opacity correction for the step: an opacity a given for a path of opacity_unit_um lets a
 * step of step_um transmit (1 − a)^(step/unit). Applied to table entries on the host. */
TZ_INLINE float tz_correct_opacity(float a, float step_over_unit) {
    if (a <= 0.0f) return 0.0f;
    if (a >= 1.0f) return 1.0f;
    return 1.0f - tz_pow(1.0f - a, step_over_unit);
}

/* Phong with one white point light at the eye (the "miner's lamp"): light, view and half
 * vectors all equal −dir, so the diffuse and specular terms both depend on |n·dir| only.
 * The test is two-sided because in fluorescence data a surface is seen from either side.
 * grad_um is the gradient in physical units; a zero gradient (a homogeneous region) has no
 * normal: it gets the full diffuse light (uniform interiors are not darkened) but no
 * highlight, which belongs to surfaces.
 * Returns the factor applied to the channel colour, and the additive white specular term. */
TZ_INLINE float tz_pow_int(float x, tz_int32 n) {
    /* x^n by repeated squaring: exact to a few ulp, and far cheaper than pow() per sample. */
    float result = 1.0f;
    while (n > 0) {
        if (n & 1) result *= x;
        x *= x;
        n >>= 1;
    }
    return result;
}

TZ_INLINE void tz_phong(const float grad_um[3], const float dir[3], float ambient, float diffuse,
                        float specular, tz_int32 shininess, float* colour_factor,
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
    *specular_term = specular * tz_pow_int(cos_theta, shininess);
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

#ifdef __cplusplus
#include <cstddef>
static_assert(sizeof(TzCamera) == 80, "TzCamera layout must match the OpenCL side");
static_assert(sizeof(TzChannelParams) == 32, "TzChannelParams layout must match");
static_assert(offsetof(TzChannelParams, lut_offset) == 24, "TzChannelParams layout must match");
static_assert(offsetof(TzRenderParams, step_um) == 48, "TzRenderParams layout must match");
static_assert(offsetof(TzRenderParams, channels) == 96, "TzRenderParams layout must match");
static_assert(sizeof(TzRenderParams) == 96 + 32 * TZ_MAX_CHANNELS, "TzRenderParams layout");
static_assert(sizeof(TzGridParams) == 64, "TzGridParams layout must match");
static_assert(offsetof(TzGridParams, distance_unit_um) == 48, "TzGridParams layout must match");
#endif

#endif /* TINVIZ_SHARED_H */
