/* raycast_packet.cl — the ray casting kernel for CPU devices: a packet of 8 rays per work-item,
 * the rays in the lanes of OpenCL's 8-wide vector types.
 *
 * Why a second kernel: on a CPU, PoCL runs a work-group's work-items as iterations of a loop and
 * vectorises that loop only where all work-items take the same path. In raycast.cl every ray's
 * sample loop has its own trip count (its own entry, exit, jumps and termination), so each ray
 * runs in scalar code. Here the sample loop belongs to the packet: the lanes step together,
 * each lane masked off once its ray has left the volume or terminated, and the per-sample
 * arithmetic is written in float8/int8, which PoCL compiles to AVX2/AVX-512 instructions. (Lane
 * loops left to LLVM's auto-vectoriser were not vectorised: PoCL 3.1 reports unknown
 * dependences through the private arrays; docs/performance.md.) Reads of the volume, the tables
 * and the encodings stay per lane (x86 has no byte gathers).
 *
 * It computes what raycast.cl and the reference compute, lane by lane, with the same formulas;
 * the conformance matrix runs both kernels against the reference. Where the two differ:
 *  - Empty-space skipping is the packet's: it jumps only when every live lane stands in free
 *    space, by the smallest of their jumps. A lane may thus take samples its own ray would have
 *    jumped; they lie in cells that classify to zero opacity and add nothing.
 *  - Each lane's sample reads all channels of a vertex in one load (channels interleaved per
 *    voxel, TzGridParams.channel_stride == 1; the host pads the voxel buffer for the last
 *    voxel's over-read). Planar channels are read one by one.
 * Rays of a packet are neighbours, 4 × 2 pixels, so they mostly agree on cells and jumps.
 *
 * On GPUs the one-ray-per-work-item kernel stays: there the hardware runs work-items in SIMD.
 *
 * Compile-time parameters: TZ_CHANNELS and TZ_SAMPLE_T, as raycast.cl; TZ_LOD 0 when the frame
 * uses one level (level 0, or the one coarser level all its samples lie on:
 * TzRenderParams.frame_level), 1 (the default) when rays may use several levels;
 * TZ_BRICK_CACHE 1 (with TZ_LOD 0): level 0 is read from the brick cache as raycast.cl reads it,
 * each lane from its brick's slot where the brick is resident and from the kernels' level 0
 * (the stand-in) where not.
 * With TZ_LOD 0, what depends on a lane's level is the same for every lane and stays scalar:
 * the per-lane level state costs some twenty vector registers in the sample loop, where the
 * 24 registers of trilinear vertex values already live (measured: docs/performance.md).
 */
#ifndef TZ_CHANNELS
#define TZ_CHANNELS 3
#endif
#ifndef TZ_SAMPLE_T
#define TZ_SAMPLE_T ushort
#endif
#ifndef TZ_LOD
#define TZ_LOD 1
#endif
#ifndef TZ_BRICK_CACHE
#define TZ_BRICK_CACHE 0
#endif
#if TZ_BRICK_CACHE && TZ_LOD
#error "the brick cache serves frames of one level (TZ_LOD 0)"
#endif

#include "tinviz_shared.h"

#define TZ_LANES 8
/* A packet's pixels: TZ_PACKET_COLUMNS × (TZ_LANES / TZ_PACKET_COLUMNS), lane j at column
 * j % TZ_PACKET_COLUMNS of row j / TZ_PACKET_COLUMNS. Two rows of four agree more on cells, jumps
 * and stops than eight in a row: 0.93–0.95× the frame, the same pixels (docs/performance.md). The
 * host sizes the work to match and passes the same value. */
#ifndef TZ_PACKET_COLUMNS
#define TZ_PACKET_COLUMNS 4
#endif
#if TZ_LANES % TZ_PACKET_COLUMNS != 0
#error "a packet's lanes fill whole rows"
#endif
#define TZ_PACKET_ROWS (TZ_LANES / TZ_PACKET_COLUMNS)

/* All channels of one voxel in one load, as 32-bit words: 8-bit samples four to a word, 16-bit
 * ones two (at most 8 channels: 4 words). Eight lanes' voxels are moved into lanes word by word,
 * one insert per lane, and each channel is then a shift and a mask of its word: converting the
 * samples to floats first and transposing those took three shuffles per lane and channel
 * (docs/decisions.md). The host pads the voxel buffer by 8 samples for the last voxel's
 * over-read. */
#define TZ_SAMPLE_BITS (8 * (int)sizeof(TZ_SAMPLE_T))
#define TZ_VOXEL_WORDS ((TZ_CHANNELS * TZ_SAMPLE_BITS + 31) / 32)
inline uint4 tz_voxel_words(global const TZ_SAMPLE_T* voxel) {
    global const uchar* p = (global const uchar*)voxel;
    if (TZ_VOXEL_WORDS == 1) return (uint4)(as_uint(vload4(0, p)), 0u, 0u, 0u);
    if (TZ_VOXEL_WORDS == 2) return (uint4)(as_uint2(vload8(0, p)), 0u, 0u);
    return as_uint4(vload16(0, p));
}

/* One vertex of eight lanes, all channels, from channel-interleaved voxels: `at` is each lane's
 * voxel in samples from p; where `take`, values[l][n] becomes channel l's sample. */
inline void tz_read_vertex8(global const TZ_SAMPLE_T* p, uint8 at, int8 take, int n,
                            float8 values[TZ_CHANNELS][8]) {
    const uint4 b0 = tz_voxel_words(p + at.s0), b1 = tz_voxel_words(p + at.s1), b2 = tz_voxel_words(p + at.s2),
                b3 = tz_voxel_words(p + at.s3), b4 = tz_voxel_words(p + at.s4), b5 = tz_voxel_words(p + at.s5),
                b6 = tz_voxel_words(p + at.s6), b7 = tz_voxel_words(p + at.s7);
    uint8 words[4];
    words[0] = (uint8)(b0.x, b1.x, b2.x, b3.x, b4.x, b5.x, b6.x, b7.x);
    words[1] = TZ_VOXEL_WORDS > 1 ? (uint8)(b0.y, b1.y, b2.y, b3.y, b4.y, b5.y, b6.y, b7.y) : (uint8)0u;
    words[2] = TZ_VOXEL_WORDS > 2 ? (uint8)(b0.z, b1.z, b2.z, b3.z, b4.z, b5.z, b6.z, b7.z) : (uint8)0u;
    words[3] = TZ_VOXEL_WORDS > 3 ? (uint8)(b0.w, b1.w, b2.w, b3.w, b4.w, b5.w, b6.w, b7.w) : (uint8)0u;
    const uint mask = (1u << TZ_SAMPLE_BITS) - 1u;
    #pragma unroll
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        const int bit = l * TZ_SAMPLE_BITS;
        const float8 fetched = convert_float8((words[bit / 32] >> (uint)(bit % 32)) & mask);
        values[l][n] = select(values[l][n], fetched, take);
    }
}

/* For E9's addresses computed by shifts (brick edge 2^shift): the voxels of a row of bricks
 * (Bx·C³) and of a slab of them (Bx·By·C³) on a level. */
inline uint tz_brick_row(constant const TzGridParams* g, int shift) {
    return (uint)(g->padded_size[0] >> shift) << (3 * shift);
}
inline uint tz_brick_slab(constant const TzGridParams* g, int shift) {
    return tz_brick_row(g, shift) * (uint)(g->padded_size[1] >> shift);
}

/* raycast.cl's empty-space jump, in samples, for eight lanes' free radii. */
#define TZ_JUMP8(free_cells, unit, step) (convert_int8(ceil(convert_float8(free_cells) * (unit) / (step))) - 1)

/* Per-lane reads: p[i] for each lane's index. Lanes masked off must pass a valid index (0). */
inline float8 tz_gather_float(global const float* p, int8 i) {
    return (float8)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7]);
}
inline int8 tz_gather_uchar(global const uchar* p, int8 i) {
    return (int8)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7]);
}
inline int8 tz_gather_uint(global const uint* p, int8 i) {
    return (int8)((int)p[i.s0], (int)p[i.s1], (int)p[i.s2], (int)p[i.s3], (int)p[i.s4], (int)p[i.s5],
                  (int)p[i.s6], (int)p[i.s7]);
}

/* any() of a lane mask without branches: PoCL's any() tests the lanes one by one, each test a
 * branch that depends on the data (measured: docs/performance.md). */
inline int tz_any(int8 v) {
    const int4 a = v.lo | v.hi;
    const int2 b = a.lo | a.hi;
    return (b.x | b.y) < 0;
}

inline int tz_min_lane(int8 v) {
    const int4 a = min(v.lo, v.hi);
    const int2 b = min(a.lo, a.hi);
    return min(b.x, b.y);
}

inline int tz_max_lane(int8 v) {
    const int4 a = max(v.lo, v.hi);
    const int2 b = max(a.lo, a.hi);
    return max(b.x, b.y);
}

/* tz_intersect_slabs' step for one axis, eight rays from one origin: narrows [t0, t1] to the
 * slab [lo, hi]; a ray parallel to it stays as it is, or misses (hit cleared) outside it. */
inline void tz_slab8(float origin, float8 dir, float lo, float hi, float8* t0, float8* t1, int8* hit) {
    const int8 parallel = dir == 0.0f;
    if (origin < lo || origin > hi) *hit &= ~parallel;
    const float8 inv = 1.0f / dir;
    const float8 ta = (lo - origin) * inv, tb = (hi - origin) * inv;
    const int8 swap = ta > tb;
    *t0 = select(fmax(*t0, select(ta, tb, swap)), *t0, parallel);
    *t1 = select(fmin(*t1, select(tb, ta, swap)), *t1, parallel);
}

/* Elements m of the 24 values (r, g, b) (lane j's r, g, b: j, 8 + j, 16 + j). In float8 pieces:
 * a float16 argument to PoCL's shuffle2 draws an ABI warning without AVX-512. */
inline float8 tz_pick8(float8 r, float8 g, float8 b, uint8 m) {
    return select(shuffle2(r, g, m & 15u), shuffle(b, m & 7u), m >= 16u);
}
inline float4 tz_pick4(float8 r, float8 g, float8 b, uint4 m) {
    return select(shuffle2(r, g, m & 15u), shuffle(b, m & 7u), m >= 16u);
}

/* Eight lanes' RGB into an image of RGB triples, lane j at pixel at[j] (none where negative). */
inline void tz_store_rgb8(global float* image, const int at[TZ_LANES], float8 r, float8 g, float8 b) {
    if (at[0] >= 0 && at[TZ_LANES - 1] == at[0] + TZ_LANES - 1) {
        /* Eight consecutive pixels (an adaptive pass's list): 24 floats in a row. */
        global float* p = image + 3 * at[0];
        vstore8(tz_pick8(r, g, b, (uint8)(0, 8, 16, 1, 9, 17, 2, 10)), 0, p);
        vstore8(tz_pick8(r, g, b, (uint8)(18, 3, 11, 19, 4, 12, 20, 5)), 1, p);
        vstore8(tz_pick8(r, g, b, (uint8)(13, 21, 6, 14, 22, 7, 15, 23)), 2, p);
        return;
    }
#if TZ_PACKET_COLUMNS == 4 && TZ_LANES == 8
    if (at[0] >= 0 && at[3] == at[0] + 3 && at[4] >= 0 && at[7] == at[4] + 3) {
        /* A frame's packet inside the image: two rows of four pixels, 12 floats each. */
        global float* p = image + 3 * at[0];
        vstore8(tz_pick8(r, g, b, (uint8)(0, 8, 16, 1, 9, 17, 2, 10)), 0, p);
        vstore4(tz_pick4(r, g, b, (uint4)(18, 3, 11, 19)), 2, p);
        global float* q = image + 3 * at[4];
        vstore8(tz_pick8(r, g, b, (uint8)(4, 12, 20, 5, 13, 21, 6, 14)), 0, q);
        vstore4(tz_pick4(r, g, b, (uint4)(22, 7, 15, 23)), 2, q);
        return;
    }
#endif
    float r_l[TZ_LANES], g_l[TZ_LANES], b_l[TZ_LANES];
    vstore8(r, 0, r_l);
    vstore8(g, 0, g_l);
    vstore8(b, 0, b_l);
    for (int j = 0; j < TZ_LANES; ++j)
        if (at[j] >= 0) vstore3((float3)(r_l[j], g_l[j], b_l[j]), at[j], image);
}

/* tz_lod_shift for eight lanes' levels (a lane not yet on a level, -1, counts as level 0). */
inline int8 tz_lod_shift8(int8 level) {
    return select((int8)0, level + 1, level > 0);
}

/* tz_jitter for eight pixels: the same integer hash, lane by lane. */
inline float8 tz_jitter8(int8 x, int8 y) {
    uint8 h = as_uint8(x) * 0x8da6b343u + as_uint8(y) * 0xd8163841u + 0x9e3779b9u;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return convert_float8(h >> 8) * (1.0f / 16777216.0f);
}

/* tz_locate for eight lanes: each lane's cell (clamped to the grid's last) and place in it. */
inline void tz_locate8(const float8 og[3], const float8 dg[3], float8 t, const int8 last_cell[3], int8 cell[3],
                       float8 frac[3]) {
    #pragma unroll
    for (int a = 0; a < 3; ++a) {
        const float8 g = og[a] + t * dg[a];
        cell[a] = clamp(convert_int8(g), (int8)0, last_cell[a]);
        frac[a] = fmin(fmax(g - convert_float8(cell[a]), 0.0f), 1.0f);
    }
}

/* E3 and E4 for eight lanes (tz_interpolate, tz_trilinear_gradient). */
inline float8 tz_interpolate8(const float8 v[8], const float8 w[8]) {
    return v[0] * w[0] + v[1] * w[1] + v[2] * w[2] + v[3] * w[3] + v[4] * w[4] + v[5] * w[5] +
           v[6] * w[6] + v[7] * w[7];
}

inline void tz_gradient8(const float8 v[8], float8 x, float8 y, float8 z, float8 g[3]) {
    g[0] = (1.0f - y) * (v[1] - v[0] + z * (v[4] - v[3] + v[0] - v[1])) +
           y * (v[6] - v[2] + z * (v[7] - v[5] + v[2] - v[6]));
    g[1] = (1.0f - x) * (v[2] - v[0] + z * (v[5] - v[3] + v[0] - v[2])) +
           x * (v[6] - v[1] + z * (v[7] - v[4] + v[1] - v[6]));
    g[2] = (1.0f - x) * (v[3] - v[0] + y * (v[5] - v[2] + v[0] - v[3])) +
           x * (v[4] - v[1] + y * (v[7] - v[6] + v[1] - v[4]));
}

inline float8 tz_window8(float8 value, float low, float high) {
    return fmin(fmax((value - low) / (high - low), 0.0f), 1.0f);
}

/* tz_lookup for eight lanes; u in [0, 1]. */
inline float8 tz_lookup8(global const float* table, int size, float8 u) {
    const float8 f = u * (float)(size - 1);
    const int8 i = clamp(convert_int8(f), 0, size - 2);
    const float8 w = f - convert_float8(i);
    /* Entries i and i + 1 of each lane in one read. */
    const float2 e0 = vload2(0, table + i.s0), e1 = vload2(0, table + i.s1), e2 = vload2(0, table + i.s2),
                 e3 = vload2(0, table + i.s3), e4 = vload2(0, table + i.s4), e5 = vload2(0, table + i.s5),
                 e6 = vload2(0, table + i.s6), e7 = vload2(0, table + i.s7);
    const float8 below = (float8)(e0.x, e1.x, e2.x, e3.x, e4.x, e5.x, e6.x, e7.x);
    const float8 above = (float8)(e0.y, e1.y, e2.y, e3.y, e4.y, e5.y, e6.y, e7.y);
    return below * (1.0f - w) + above * w;
}

/* tz_pow_int for eight lanes: the same multiplications in the same order. */
inline float8 tz_pow_int8(float8 x, int n) {
    float8 result = 1.0f;
    while (n > 0) {
        if (n & 1) result *= x;
        n >>= 1;
        if (n > 0) x *= x;
    }
    return result;
}

/* The arguments are raycast.cl's (TZ_RAYCAST_ARGUMENTS), so the host drives both kernels alike.
 * Work-item (gx, gy) casts pixels x = 8·gx + j of row gy (frame mode), or entries 8·gx + j of
 * the pixel list (adaptive sampling's passes). */
kernel void tz_raycast_packet(TZ_RAYCAST_ARGUMENTS, global const uchar* block_summaries
#if TZ_BRICK_CACHE
                              , TZ_BRICK_CACHE_ARGUMENTS
#endif
                              ) {
    const int first = (int)get_global_id(0) * TZ_LANES;
    int out[TZ_LANES]; /* where each lane's results go; -1: no pixel (past the row or the list) */
    int plane;
    const float step = params->step_um;
    const float spacing[3] = {params->spacing_um[0], params->spacing_um[1], params->spacing_um[2]};
    const float box_max[3] = {(float)(params->size[0] - 1) * spacing[0],
                              (float)(params->size[1] - 1) * spacing[1],
                              (float)(params->size[2] - 1) * spacing[2]};
    const float origin[3] = {camera.eye[0], camera.eye[1], camera.eye[2]};

    /* Clipping keeps one interval of each ray (tz_clip_interval). */
    const float crop_min[3] = {params->crop_min[0], params->crop_min[1], params->crop_min[2]};
    const float crop_max[3] = {params->crop_max[0], params->crop_max[1], params->crop_max[2]};
    float planes[4 * TZ_MAX_CLIP_PLANES];
    for (int i = 0; i < 4 * params->clip_plane_count; ++i) planes[i] = params->clip_planes[i / 4][i % 4];

#if !TZ_LOD
    /* One level for the whole frame: level 0 as uploaded (the volume's, or a coarser level of
     * its pyramid where the volume is too large for the device; the box stays the volume's), or
     * the coarser level every sample of the frame lies on (TzRenderParams.frame_level), whose
     * samples are every 2^shift-th index (shift = tz_lod_shift(level)): k counts them. Rays run
     * in that level's grid. */
#if TZ_BRICK_CACHE
    const int level = 0;
#else
    const int level = params->frame_level;
#endif
    const int shift = tz_lod_shift(level);
    constant const TzGridParams* level_grid = grid + level;
    const float grid_spacing[3] = {level_grid->spacing_um[0], level_grid->spacing_um[1], level_grid->spacing_um[2]};
#endif
    /* Ray set-up, the eight lanes at once: done lane by lane it took 14 % of a coloc frame
     * (docs/performance.md). The shared scalar functions' formulas (tz_ray_direction,
     * tz_intersect_slabs, tz_clip_interval, tz_jitter, tz_first_sample, tz_grid_ray), operation
     * for operation, so the rays are the same. */
    int8 px, py, out8;
    if (pixel_count > 0) {
        int x_l[TZ_LANES], y_l[TZ_LANES], o_l[TZ_LANES];
        for (int j = 0; j < TZ_LANES; ++j) {
            const int i = first + j;
            const uint packed = i < pixel_count ? pixel_list[i] : 0u;
            x_l[j] = (int)(packed & 0xffffu);
            y_l[j] = (int)(packed >> 16);
            o_l[j] = i < pixel_count ? i : -1;
        }
        px = vload8(0, x_l);
        py = vload8(0, y_l);
        out8 = vload8(0, o_l);
    } else {
        const int8 lane = (int8)(0, 1, 2, 3, 4, 5, 6, 7);
        px = TZ_PACKET_COLUMNS * (int)get_global_id(0) + lane % TZ_PACKET_COLUMNS;
        py = TZ_PACKET_ROWS * (int)get_global_id(1) + lane / TZ_PACKET_COLUMNS;
        out8 = select((int8)-1, py * camera.width + px, (px < camera.width) & (py < camera.height));
    }
    vstore8(out8, 0, out);
    plane = pixel_count > 0 ? pixel_count : camera.width * camera.height;
    float8 dir[3];
    {
        const float8 sx = 2.0f * (convert_float8(px) + 0.5f) / (float)camera.width - 1.0f;
        const float8 sy = 1.0f - 2.0f * (convert_float8(py) + 0.5f) / (float)camera.height;
        float8 len2 = 0.0f;
        for (int a = 0; a < 3; ++a) {
            dir[a] = camera.forward[a] + sx * camera.right[a] + sy * camera.up[a];
            len2 += dir[a] * dir[a];
        }
        const float8 inv_len = 1.0f / sqrt(len2);
        for (int a = 0; a < 3; ++a) dir[a] *= inv_len;
    }
    float8 t_enter = -1e30f, t_box_exit = 1e30f, t_low = -1e30f, t_high = 1e30f;
    int8 hit = -1, kept = -1;
    for (int a = 0; a < 3; ++a) {
        tz_slab8(origin[a], dir[a], 0.0f, box_max[a], &t_enter, &t_box_exit, &hit);
        tz_slab8(origin[a], dir[a], crop_min[a], crop_max[a], &t_low, &t_high, &kept);
    }
    hit &= (t_enter <= t_box_exit) & (t_box_exit >= 0.0f);
    kept &= t_low <= t_high;
    for (int i = 0; i < params->clip_plane_count; ++i) {
        const float* q = planes + 4 * i;
        const float at_origin = q[0] * origin[0] + q[1] * origin[1] + q[2] * origin[2] + q[3];
        const float8 rate = q[0] * dir[0] + q[1] * dir[1] + q[2] * dir[2];
        if (at_origin < 0.0f) kept &= rate != 0.0f; /* parallel, on the removed side */
        const float8 t_plane = -at_origin / rate;
        t_low = select(t_low, fmax(t_low, t_plane), rate > 0.0f);
        t_high = select(t_high, fmin(t_high, t_plane), rate < 0.0f);
    }
    kept &= t_low <= t_high;
    int8 live = hit & kept & (out8 >= 0); /* -1: still sampling (inside the volume, not terminated) */
    const float8 t_start = fmax(t_enter, 0.0f) + (params->jitter ? tz_jitter8(px, py) * step : (float8)0.0f);
    const float8 t_exit = fmin(t_box_exit, t_high);
    int8 first_k = select((int8)0, convert_int8(ceil((t_low - t_start) / step)), t_low > t_start);
#if !TZ_LOD
    /* In the level's samples: the ray begins on it at k_first rounded up (tz_lod_starts). */
    first_k = (first_k + (1 << shift) - 1) >> shift;
#endif
    const int8 k_first = select((int8)0x7fffffff, first_k, live); /* each lane's first sample (clipping) */
    float og_l[3][TZ_LANES], dg_l[3][TZ_LANES], dir_l[3][TZ_LANES];
    for (int a = 0; a < 3; ++a) vstore8(dir[a], 0, dir_l[a]);
#if TZ_LOD
    /* Level of detail (tz_lod_starts): each lane's first sample index per level. */
    const int levels = params->lod_levels > 1 ? params->lod_levels : 1;
    const float theta = tz_pixel_angle(&camera);
    int K_l[TZ_MAX_LOD_LEVELS][TZ_LANES];
    {
        float start_l[TZ_LANES];
        int first_l[TZ_LANES];
        vstore8(t_start, 0, start_l);
        vstore8(select((int8)0, k_first, live), 0, first_l);
        for (int j = 0; j < TZ_LANES; ++j) {
            int K[TZ_MAX_LOD_LEVELS];
            tz_lod_starts(levels, params->lod_scale_um, theta, start_l[j], step, first_l[j], K);
            for (int l = 0; l < TZ_MAX_LOD_LEVELS; ++l) K_l[l][j] = K[l];
        }
    }
    int8 K8[TZ_MAX_LOD_LEVELS];
    for (int l = 0; l < TZ_MAX_LOD_LEVELS; ++l) K8[l] = vload8(0, K_l[l]);
#endif
    float8 og[3], dg[3];
    for (int a = 0; a < 3; ++a) {
#if TZ_LOD
        og[a] = 0.0f; /* set per lane with its level */
        dg[a] = 0.0f;
#else
        /* Rays in the level's grid (tz_grid_ray); the per-lane copies are the iso surfaces'. */
        og[a] = origin[a] / grid_spacing[a];
        dg[a] = dir[a] / grid_spacing[a];
        vstore8(og[a], 0, og_l[a]);
        vstore8(dg[a], 0, dg_l[a]);
#endif
    }
#if TZ_BRICK_CACHE
    /* Level 0 at full resolution (the cache's grid), as raycast.cl. */
    const float spacing0[3] = {cache->spacing_um[0], cache->spacing_um[1], cache->spacing_um[2]};
    float8 og0[3], dg0[3];
    int8 last_cell0[3];
    float inv_spacing0[3];
    for (int a = 0; a < 3; ++a) {
        og0[a] = origin[a] / spacing0[a];
        dg0[a] = dir[a] / spacing0[a];
        last_cell0[a] = cache->cells[a] - 1;
        inv_spacing0[a] = 1.0f / spacing0[a];
    }
    const int E = TZ_CACHE_BRICK_EDGE, A = TZ_CACHE_SLOT_EDGE;
    /* Per lane: the brick last entered, the channels that may show in it, its slot. */
    int8 cached_brick = -1, brick_channels = 0, brick_slot = (int8)(int)TZ_NOT_RESIDENT;
#endif
    float8 tau[TZ_CHANNELS], composite[3 * TZ_CHANNELS], combined[3];
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        tau[l] = 1.0f;
        composite[3 * l] = composite[3 * l + 1] = composite[3 * l + 2] = 0.0f;
    }
    combined[0] = combined[1] = combined[2] = 0.0f;
    /* The other modes' state (TZ_MODE_*): MIP maxima; iso surfaces met, lane by lane. */
    int modes[TZ_MAX_CHANNELS];
    int any_other_mode = 0;
    float8 mip_max[TZ_CHANNELS];
    float iso_rgb_l[TZ_CHANNELS][3][TZ_LANES], iso_depth_l[TZ_CHANNELS][TZ_LANES];
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        modes[l] = params->channels[l].mode;
        any_other_mode |= modes[l] != TZ_MODE_COMPOSITE;
        mip_max[l] = 0.0f;
        for (int j = 0; j < TZ_LANES; ++j) iso_depth_l[l][j] = 1e30f;
    }

    const int skip_empty = (accelerations & TZ_SKIP_EMPTY_SPACE) != 0u;
    const int use_homogeneous = (accelerations & TZ_HOMOGENEOUS_CELLS) != 0u;
    const float termination =
        (accelerations & TZ_EARLY_TERMINATION) != 0u ? params->termination_tau : 0.0f;
    const int interleaved = grid->channel_stride == 1; /* every level is laid out alike */
    const int all_channels = (1 << TZ_CHANNELS) - 1;

    /* E9's tables G, H, I computed rather than read where the brick edge C is a power of two
     * (the default, 8, the same on every level): G[x] = (x / C)·C³ + x mod C,
     * H[y] = (y / C)·Bx·C³ + (y mod C)·C, I[z] = (z / C)·Bx·By·C³ + (z mod C)·C², with Bx·C³ and
     * Bx·By·C³ (brick_row, brick_slab) the samples of a row and of a slab of bricks. Six per-lane
     * table reads per cell entry cost 7 % of the frame (docs/performance.md). */
    const int edge = grid->brick_edge;
    const int brick_shift = edge > 0 && (edge & (edge - 1)) == 0 ? 31 - clz(edge) : -1;
    const int brick_mask = edge - 1;
#if TZ_LOD
    /* Per lane, what depends on its level (TzGridParams of that level): set when the lane's
     * level changes, a few times per ray. */
    int8 level = -1;
    int8 shift = 0;    /* each lane's tz_lod_shift(level): its samples are every 2^shift-th index */
    int top_shift = 0; /* the largest shift among the lanes: opacity needs that many squarings */
    uint8 voxel_offset = 0u, voxel_stride = 1u, channel_stride = 1u, brick_row = 0u, brick_slab = 0u;
    int8 cells_x = 1, cells_y = 1, cell_offset = 0, table_g = 0, table_h = 0, table_i = 0, last_cell[3];
    float8 inv_spacing[3], level_step = step, unit = 1.0f;
    for (int a = 0; a < 3; ++a) {
        last_cell[a] = 0;
        inv_spacing[a] = 1.0f;
    }
    int level_of_l[TZ_LANES];
    for (int j = 0; j < TZ_LANES; ++j) level_of_l[j] = -1;
#else
    /* One level: the same for every lane. A coarser level's sample spans 2^shift steps: as
     * many squarings of the transmittance as the multi-level kernel's (top_shift). */
    const int top_shift = shift;
    constant const TzGridParams* lg = level_grid;
    const uint voxel_offset = lg->voxel_offset, voxel_stride = (uint)lg->voxel_stride;
    const uint channel_stride = (uint)lg->channel_stride;
    const int cells_x = lg->cells[0], cells_y = lg->cells[1], cell_offset = lg->cell_offset;
    const int summary_offset = lg->summary_offset;
    const int blocks_x = (cells_x + (1 << TZ_SUMMARY_SHIFT) - 1) >> TZ_SUMMARY_SHIFT;
    const int blocks_y = (cells_y + (1 << TZ_SUMMARY_SHIFT) - 1) >> TZ_SUMMARY_SHIFT;
    const int table_g = lg->table_offset[0], table_h = lg->table_offset[1], table_i = lg->table_offset[2];
    const int last_cell[3] = {lg->cells[0] - 1, lg->cells[1] - 1, lg->cells[2] - 1};
    const float inv_spacing[3] = {1.0f / lg->spacing_um[0], 1.0f / lg->spacing_um[1], 1.0f / lg->spacing_um[2]};
    const float level_step = step * (float)(1 << shift), unit = lg->distance_unit_um;
    int level_of_l[TZ_LANES];
    for (int j = 0; j < TZ_LANES; ++j) level_of_l[j] = level;
    const uint brick_row = tz_brick_row(lg, max(brick_shift, 0)), brick_slab = tz_brick_slab(lg, max(brick_shift, 0));
#endif

    /* Per lane, what depends on the cell alone is fetched when the lane enters a new cell. */
    int8 cached_cell = -1;
    int8 homogeneous = 0;
    float8 values[TZ_CHANNELS][8];
    for (int l = 0; l < TZ_CHANNELS; ++l)
        for (int n = 0; n < 8; ++n) values[l][n] = 0.0f;

    /* Each lane's next sample index (an element of its set S, tz_lod_next); the packet
     * visits the smallest over its live lanes, and the lanes whose next sample it is take it. */
#if TZ_LOD
    int8 next = K8[0]; /* k_first, or where the lane begins on a coarser level */
#else
    /* One level: S is every 2^shift-th sample index, and the lanes step together (one k, in
     * the level's samples). */
    int k = tz_min_lane(k_first);
#endif
    for (;;) {
#if TZ_LOD
        if (!tz_any(live)) break;
        const int k = tz_min_lane(select((int8)0x7fffffff, next, live));
        const float8 t = t_start + (float)k * step;
        const int8 at = live & (next == (int8)k);
        live &= ~(at & (t > t_exit));
        const int8 here = at & live;
        if (!tz_any(here)) continue;
        const int8 located = here;
#else
        const float8 t = t_start + (float)(k << shift) * step; /* the multi-level kernel's t, bit for bit */
        live &= t <= t_exit;
        if (!tz_any(live)) break;
        const int8 started = (int8)k >= k_first; /* past the lane's clipped start */
        const int8 here = live & started;
        const int8 located = live; /* a lane before its start still reads its cell's free radius */
#endif

#if TZ_LOD
        /* tz_lod_level, lane by lane: the count of levels whose first sample is at or before k
         * (K is non-decreasing). */
        int8 lev = 0;
        for (int l = 1; l < levels; ++l) lev -= (int8)k >= K8[l];
        const int8 changed = here & (lev != level);
        if (tz_any(changed)) {
            int changed_l[TZ_LANES], lev_l[TZ_LANES];
            vstore8(changed, 0, changed_l);
            vstore8(lev, 0, lev_l);
            uint voff_l[TZ_LANES], vs_l[TZ_LANES], cs_l[TZ_LANES], row_l[TZ_LANES], slab_l[TZ_LANES];
            int cx_l[TZ_LANES], cy_l[TZ_LANES], coff_l[TZ_LANES];
            int tg_l[TZ_LANES], th_l[TZ_LANES], ti_l[TZ_LANES], last_l[3][TZ_LANES];
            float inv_l[3][TZ_LANES], step_l[TZ_LANES], unit_l[TZ_LANES];
            vstore8(voxel_offset, 0, voff_l);
            vstore8(voxel_stride, 0, vs_l);
            vstore8(channel_stride, 0, cs_l);
            vstore8(cells_x, 0, cx_l);
            vstore8(cells_y, 0, cy_l);
            vstore8(cell_offset, 0, coff_l);
            vstore8(table_g, 0, tg_l);
            vstore8(table_h, 0, th_l);
            vstore8(table_i, 0, ti_l);
            vstore8(brick_row, 0, row_l);
            vstore8(brick_slab, 0, slab_l);
            vstore8(level_step, 0, step_l);
            vstore8(unit, 0, unit_l);
            for (int a = 0; a < 3; ++a) {
                vstore8(last_cell[a], 0, last_l[a]);
                vstore8(inv_spacing[a], 0, inv_l[a]);
            }
            for (int j = 0; j < TZ_LANES; ++j) {
                if (!changed_l[j]) continue;
                constant const TzGridParams* lg = grid + lev_l[j];
                level_of_l[j] = lev_l[j];
                voff_l[j] = lg->voxel_offset;
                vs_l[j] = (uint)lg->voxel_stride;
                cs_l[j] = (uint)lg->channel_stride;
                cx_l[j] = lg->cells[0];
                cy_l[j] = lg->cells[1];
                coff_l[j] = lg->cell_offset;
                tg_l[j] = lg->table_offset[0];
                th_l[j] = lg->table_offset[1];
                ti_l[j] = lg->table_offset[2];
                row_l[j] = tz_brick_row(lg, max(brick_shift, 0));
                slab_l[j] = tz_brick_slab(lg, max(brick_shift, 0));
                step_l[j] = step * (float)(1 << tz_lod_shift(lev_l[j]));
                unit_l[j] = lg->distance_unit_um;
                const float level_spacing[3] = {lg->spacing_um[0], lg->spacing_um[1], lg->spacing_um[2]};
                const float d[3] = {dir_l[0][j], dir_l[1][j], dir_l[2][j]};
                float o[3], g[3];
                tz_grid_ray(origin, d, level_spacing, o, g);
                for (int a = 0; a < 3; ++a) {
                    og_l[a][j] = o[a];
                    dg_l[a][j] = g[a];
                    inv_l[a][j] = 1.0f / level_spacing[a];
                    last_l[a][j] = lg->cells[a] - 1;
                }
            }
            level = select(level, lev, changed);
            shift = tz_lod_shift8(level);
            top_shift = tz_max_lane(shift);
            voxel_offset = vload8(0, voff_l);
            voxel_stride = vload8(0, vs_l);
            channel_stride = vload8(0, cs_l);
            cells_x = vload8(0, cx_l);
            cells_y = vload8(0, cy_l);
            cell_offset = vload8(0, coff_l);
            table_g = vload8(0, tg_l);
            table_h = vload8(0, th_l);
            table_i = vload8(0, ti_l);
            brick_row = vload8(0, row_l);
            brick_slab = vload8(0, slab_l);
            level_step = vload8(0, step_l);
            unit = vload8(0, unit_l);
            for (int a = 0; a < 3; ++a) {
                og[a] = vload8(0, og_l[a]);
                dg[a] = vload8(0, dg_l[a]);
                inv_spacing[a] = vload8(0, inv_l[a]);
                last_cell[a] = vload8(0, last_l[a]);
            }
        }
#endif
        /* (Casts to int8 below: a no-op for TZ_LOD's per-lane values, a splat of the scalars.) */
        const int8 stride = (int8)1 << (int8)shift;

#if TZ_BRICK_CACHE
        /* raycast.cl's brick step, lane by lane: level 0's cell and brick; the brick's channels
         * and slot when the lane enters it, and a mark that the frame wanted it. */
        int8 cell0[3];
        float8 frac0[3];
        tz_locate8(og0, dg0, t, last_cell0, cell0, frac0);
        const int8 brick_x = cell0[0] / E, brick_y = cell0[1] / E, brick_z = cell0[2] / E;
        const int8 brick = (brick_z * cache->bricks[1] + brick_y) * cache->bricks[0] + brick_x;
        const int8 new_brick = here & (brick != cached_brick);
        if (tz_any(new_brick)) {
            const int8 safe_brick = select((int8)0, brick, new_brick);
            brick_channels = select(brick_channels, tz_gather_uchar(brick_masks, safe_brick), new_brick);
            brick_slot = select(brick_slot, tz_gather_uint(page_table, safe_brick), new_brick);
            cached_brick = select(cached_brick, brick, new_brick);
            /* What the frame touched: the host makes these resident for the next pass. */
            int mark_l[TZ_LANES], brick_l[TZ_LANES];
            vstore8(new_brick & (brick_channels != 0), 0, mark_l);
            vstore8(brick, 0, brick_l);
            for (int j = 0; j < TZ_LANES; ++j)
                if (mark_l[j]) wanted_bricks[brick_l[j]] = (uchar)1;
        }
        const int8 empty_brick = here & (brick_channels == 0);
        if (skip_empty && tz_any(empty_brick)) {
            /* A lane in a brick no channel shows in goes on to the brick's far side, as
             * raycast.cl (the last sample before the exit, less one); the packet advances by the
             * smallest step of its live lanes, a lane that samples here taking none. */
            float8 exit = 1e30f;
            const int8 b[3] = {brick_x, brick_y, brick_z};
            #pragma unroll
            for (int a = 0; a < 3; ++a) {
                exit = select(exit, fmin(exit, (convert_float8((b[a] + 1) * E) - og0[a]) / dg0[a]), dg0[a] > 0.0f);
                exit = select(exit, fmin(exit, (convert_float8(b[a] * E) - og0[a]) / dg0[a]), dg0[a] < 0.0f);
            }
            const int8 before_exit = convert_int8(ceil((exit - t_start) / step)) - 2;
            int8 leave_out = select((int8)0, max(before_exit - (int8)k, (int8)0) + 1, empty_brick);
            leave_out = select(max(leave_out, k_first - (int8)k), leave_out, started);
            const int advance = tz_min_lane(select((int8)0x7fffffff, leave_out, live));
            if (advance > 0) {
                k += advance;
                continue;
            }
        }
        /* Lanes whose brick shows: from its slot where resident, else from the stand-in. */
        const int8 resident = here & (brick_channels != 0) & (brick_slot != (int8)(int)TZ_NOT_RESIDENT);
        const int8 standin = here & (brick_channels != 0) & ~resident;
#endif

        int8 cell[3];
        float8 frac[3];
        {
            const int8 last[3] = {(int8)last_cell[0], (int8)last_cell[1], (int8)last_cell[2]};
            tz_locate8(og, dg, t, last, cell, frac);
        }
        /* Cells are numbered across the levels (cell_offset), as raycast.cl. */
        const int8 index = cell_offset + (cell[2] * cells_y + cell[1]) * cells_x + cell[0];
#if TZ_BRICK_CACHE
        for (int a = 0; a < 3; ++a) frac[a] = select(frac[a], frac0[a], resident);
        /* The stand-in's distance field says nothing of level 0's bricks within its radius: no
         * jump, only the sample is left out (raycast.cl). */
        const int8 safe_index = select((int8)0, index, standin);
#else
        const int8 safe_index = select((int8)0, index, located); /* valid for idle lanes too */
#endif

        int8 active; /* channels that may contribute at each lane's sample */
        int8 after = (int8)k + stride; /* each lane's next sample after this one */
#if TZ_BRICK_CACHE
        if (skip_empty) {
            const int8 free_cells = tz_gather_uchar(distance_field, safe_index);
            active = select((int8)0, tz_gather_uchar(channel_masks, safe_index), standin & (free_cells == 0));
        } else {
            active = select((int8)0, (int8)all_channels, standin);
        }
        active = select(active, brick_channels, resident);
#else
        if (skip_empty) {
#if !TZ_LOD
            /* A large volume's cell bytes cost reads from memory as its vertices do: where every
             * distance in the lane's block of 8³ cells is 0, its summary gives the union of the
             * block's masks and the cell's bytes are not read (a channel of the union that
             * cannot show in the cell classifies to 0 there). docs/large-stacks.md, "Block
             * summaries". A level without summaries (offset -1: one the cache holds) reads the
             * distance here and the mask only where the packet does not jump, as before them. */
            int8 free_cells, cell_masks = 0;
            if (summary_offset >= 0) {
                const int8 block = summary_offset + ((cell[2] >> TZ_SUMMARY_SHIFT) * blocks_y +
                                                     (cell[1] >> TZ_SUMMARY_SHIFT)) * blocks_x +
                                   (cell[0] >> TZ_SUMMARY_SHIFT);
                const int8 summary = tz_gather_uchar(block_summaries, select((int8)summary_offset, block, located));
                const int8 unknown = located & (summary == 0);
                free_cells = 0;
                cell_masks = summary - 1;
                if (tz_any(unknown)) {
                    free_cells = select((int8)0, tz_gather_uchar(distance_field, safe_index), unknown);
                    cell_masks = select(cell_masks, tz_gather_uchar(channel_masks, safe_index), unknown);
                }
            } else {
                free_cells = tz_gather_uchar(distance_field, safe_index);
            }
#else
            const int8 free_cells = tz_gather_uchar(distance_field, safe_index);
#endif
            /* raycast.cl's jump, lane by lane, to the first element of S past it (tz_lod_next). */
#if !TZ_LOD
            /* The packet jumps by the smallest of its live lanes' jumps; a lane before its
             * clipped start takes no sample until then anyway. Where every live lane has
             * started (always, unless clipping moved a start), that is the jump of the smallest
             * free radius, since the jump grows with the radius: one scalar division instead
             * of eight. */
            int advance;
            if (!tz_any(live & ~started)) {
                const int smallest = tz_min_lane(select((int8)0x7fffffff, free_cells, live));
                advance = smallest > 0 ? 1 + max((int)ceil((float)smallest * unit / level_step) - 1, 0) : 0;
            } else {
                const int8 jump = TZ_JUMP8(free_cells, unit, level_step);
                int8 leave_out = select((int8)0, 1 + max(jump, (int8)0), free_cells > 0);
                leave_out = select(max(leave_out, k_first - (int8)k), leave_out, started);
                advance = tz_min_lane(select((int8)0x7fffffff, leave_out, live));
            }
            if (advance > 0) {
                k += advance;
                continue;
            }
#else
            const int8 jump = TZ_JUMP8(free_cells, unit, level_step);
            const int8 jumping = here & (free_cells > 0) & (jump > 0);
            if (tz_any(jumping)) {
                /* tz_lod_jump: not past the start of the lane's next level. */
                int8 landed = (int8)k + ((1 + max(jump, (int8)0)) << shift);
                for (int l = 1; l < levels; ++l) landed = select(landed, min(landed, K8[l]), (int8)level + 1 == (int8)l);
                for (int i = 0; i < levels; ++i) {
                    int8 l8 = 0;
                    for (int l = 1; l < levels; ++l) l8 -= landed >= K8[l];
                    const int8 m = ((int8)1 << tz_lod_shift8(l8)) - 1;
                    landed = (landed + m) & ~m;
                }
                after = select(after, landed, jumping);
            }
#endif
#if !TZ_LOD
            if (summary_offset < 0) cell_masks = tz_gather_uchar(channel_masks, safe_index);
            active = select((int8)0, cell_masks, here & (free_cells == 0));
#else
            active = select((int8)0, tz_gather_uchar(channel_masks, safe_index), here & (free_cells == 0));
#endif
        } else {
            active = select((int8)0, (int8)all_channels, here);
        }
#endif
#if TZ_LOD
        next = select(next, after, here);
#endif
        const int8 sampling = active != 0;
        if (!tz_any(sampling)) {
#if !TZ_LOD
            ++k;
#endif
            continue;
        }

        /* Lanes in a new cell read its flag and the vertex values of every channel (E9). */
#if TZ_BRICK_CACHE
        /* A lane's cell: the stand-in's index, or for a resident lane (negative) level 0's. */
        const int8 index0 = (cell0[2] * cache->cells[1] + cell0[1]) * cache->cells[0] + cell0[0];
        const int8 cell_key = select(index, -2 - index0, resident);
        const int8 entering = sampling & (cell_key != cached_cell);
        const int8 from_grid = entering & ~resident;
#else
        const int8 cell_key = index;
        const int8 entering = sampling & (index != cached_cell);
        const int8 from_grid = entering;
#endif
        if (tz_any(entering)) {
            cached_cell = select(cached_cell, cell_key, entering);
#if TZ_BRICK_CACHE
            if (tz_any(from_grid)) /* else every entering lane is resident */
#endif
            {
                /* Unsigned from here: a level's bricked samples may pass 2^31 (up to 2^32). */
                uint8 g0, g1, h0, h1, i0, i1;
                if (brick_shift >= 0) {
                    const int8 x0 = select((int8)0, cell[0], from_grid), y0 = select((int8)0, cell[1], from_grid),
                               z0 = select((int8)0, cell[2], from_grid);
                    const int8 x1 = x0 + 1, y1 = y0 + 1, z1 = z0 + 1;
                    const int b = brick_shift;
                    g0 = as_uint8(((x0 >> b) << (3 * b)) + (x0 & brick_mask));
                    g1 = as_uint8(((x1 >> b) << (3 * b)) + (x1 & brick_mask));
                    h0 = as_uint8(y0 >> b) * (uint8)brick_row + as_uint8((y0 & brick_mask) << b);
                    h1 = as_uint8(y1 >> b) * (uint8)brick_row + as_uint8((y1 & brick_mask) << b);
                    i0 = as_uint8(z0 >> b) * (uint8)brick_slab + as_uint8((z0 & brick_mask) << (2 * b));
                    i1 = as_uint8(z1 >> b) * (uint8)brick_slab + as_uint8((z1 & brick_mask) << (2 * b));
                } else {
                    const int8 cx = select((int8)table_g, table_g + cell[0], from_grid);
                    const int8 cy = select((int8)table_h, table_h + cell[1], from_grid);
                    const int8 cz = select((int8)table_i, table_i + cell[2], from_grid);
                    g0 = as_uint8(tz_gather_uint(brick_tables, cx)), g1 = as_uint8(tz_gather_uint(brick_tables, cx + 1));
                    h0 = as_uint8(tz_gather_uint(brick_tables, cy)), h1 = as_uint8(tz_gather_uint(brick_tables, cy + 1));
                    i0 = as_uint8(tz_gather_uint(brick_tables, cz)), i1 = as_uint8(tz_gather_uint(brick_tables, cz + 1));
                }
                const uint8 address[8] = {g0 + h0 + i0, g1 + h0 + i0, g0 + h1 + i0, g0 + h0 + i1,
                                          g1 + h0 + i1, g0 + h1 + i1, g1 + h1 + i0, g1 + h1 + i1};
                const int8 entered = select((int8)0, index, from_grid);
                const int8 flags = tz_gather_uint(homogeneous_flags, entered >> 5);
                homogeneous = select(homogeneous, use_homogeneous ? -((flags >> (entered & 31)) & 1) : (int8)0,
                                     from_grid);
                const uint8 lane_base = select((uint8)0u, (uint8)voxel_offset, from_grid);
                if (interleaved) {
                    #pragma unroll
                    for (int n = 0; n < 8; ++n)
                        tz_read_vertex8(voxels, lane_base + address[n] * (uint8)voxel_stride, from_grid, n, values);
                } else {
                    for (int n = 0; n < 8; ++n)
                        for (int l = 0; l < TZ_CHANNELS; ++l) {
                            const uint8 i = lane_base + address[n] * (uint8)voxel_stride + (uint)l * (uint8)channel_stride;
                            const float8 fetched = (float8)(voxels[i.s0], voxels[i.s1], voxels[i.s2], voxels[i.s3],
                                                            voxels[i.s4], voxels[i.s5], voxels[i.s6], voxels[i.s7]);
                            values[l][n] = select(values[l][n], fetched, from_grid);
                        }
                }
            }
#if TZ_BRICK_CACHE
            const int8 from_slot = entering & resident;
            if (tz_any(from_slot)) {
                /* raycast.cl's read of a resident cell: its eight vertices in the brick's slot, all
                 * channels; homogeneous where they agree in every channel (the flags' definition),
                 * so that a frame with every brick resident is the uncapped frame bit for bit. */
                const int C = TZ_CHANNELS, dx = C, dy = A * C, dz = A * A * C;
                const int offsets[8] = {0, dx, dy, dz, dx + dz, dy + dz, dx + dy, dx + dy + dz};
                const int8 in_brick =
                    (((cell0[2] - brick_z * E) * A + cell0[1] - brick_y * E) * A + cell0[0] - brick_x * E) * C;
                /* Unsigned: the slots may hold more than 2^31 samples (their offsets are 32-bit). */
                const uint8 slot_base =
                    select((uint8)0u, as_uint8(brick_slot) * (uint)cache->slot_samples + as_uint8(in_brick), from_slot);
                #pragma unroll
                for (int n = 0; n < 8; ++n) tz_read_vertex8(cache_voxels, slot_base + (uint)offsets[n], from_slot, n, values);
                int8 equal = -1;
                for (int l = 0; l < TZ_CHANNELS; ++l)
                    for (int n = 1; n < 8; ++n) equal &= values[l][n] == values[l][0];
                homogeneous = select(homogeneous, use_homogeneous ? equal : (int8)0, from_slot);
            }
#endif
        }

        float8 weights[8]; /* tz_trilinear_weights, shared by all channels */
        {
            const float8 x = frac[0], y = frac[1], z = frac[2];
            const float8 ix = 1.0f - x, iy = 1.0f - y, iz = 1.0f - z;
            const float8 ixiy = ix * iy, xiy = x * iy, ixy = ix * y, xy = x * y;
            weights[0] = ixiy * iz;
            weights[1] = xiy * iz;
            weights[2] = ixy * iz;
            weights[3] = ixiy * z;
            weights[4] = xiy * z;
            weights[5] = ixy * z;
            weights[6] = xy * iz;
            weights[7] = xy * z;
        }
        /* The gradient's cells per µm: the lane's grid's (tz_physical_gradient). */
        float8 gradient_scale[3];
        for (int a = 0; a < 3; ++a) {
            gradient_scale[a] = inv_spacing[a];
#if TZ_BRICK_CACHE
            gradient_scale[a] = select(gradient_scale[a], (float8)inv_spacing0[a], resident);
#endif
        }
        const int any_homogeneous = tz_any(homogeneous & sampling);
        const int any_general = tz_any(~homogeneous & sampling);

        float8 alpha[TZ_CHANNELS], rgb[3 * TZ_CHANNELS];
        #pragma unroll
        for (int l = 0; l < TZ_CHANNELS; ++l) {
            int8 on = ((active >> l) & 1) != 0;
            alpha[l] = 0.0f;
            rgb[3 * l] = rgb[3 * l + 1] = rgb[3 * l + 2] = 0.0f;
            constant const TzChannelParams* ch = &params->channels[l];
            const float low = ch->window_low, high = ch->window_high;
            const float8* v = values[l];
            if (modes[l] == TZ_MODE_ISO) {
                on &= tau[l] != 0.0f; /* not yet at its surface */
                const int8 crossing = on & (tz_interpolate8(v, weights) >= ch->iso_value);
                if (!tz_any(crossing)) continue;
                int crossing_l[TZ_LANES], start_l_k[TZ_LANES];
                float t_l[TZ_LANES];
                vstore8(crossing, 0, crossing_l);
#if TZ_LOD
                vstore8(K8[0], 0, start_l_k);
#else
                vstore8(k_first, 0, start_l_k);
#endif
                vstore8(t, 0, t_l);
                for (int j = 0; j < TZ_LANES; ++j) {
                    if (!crossing_l[j]) continue;
                    /* The lane's level, as raycast.cl's iso surface reads it. */
                    constant const TzGridParams* lg = grid + level_of_l[j];
                    const float lane_og[3] = {og_l[0][j], og_l[1][j], og_l[2][j]};
                    const float lane_dg[3] = {dg_l[0][j], dg_l[1][j], dg_l[2][j]};
                    const float lane_dir[3] = {dir_l[0][j], dir_l[1][j], dir_l[2][j]};
                    const int lane_last[3] = {lg->cells[0] - 1, lg->cells[1] - 1, lg->cells[2] - 1};
                    const float lane_inv[3] = {1.0f / lg->spacing_um[0], 1.0f / lg->spacing_um[1],
                                               1.0f / lg->spacing_um[2]};
#if TZ_LOD
                    int K[TZ_MAX_LOD_LEVELS];
                    for (int m = 0; m < TZ_MAX_LOD_LEVELS; ++m) K[m] = K_l[m][j];
#endif
                    float surface[3];
                    iso_depth_l[l][j] = tz_iso_surface(
                        voxels + lg->voxel_offset, brick_tables + lg->table_offset[0], brick_tables + lg->table_offset[1],
                        brick_tables + lg->table_offset[2], lg->voxel_stride, lg->channel_stride, l, params,
                        color_tables, lane_og, lane_dg, lane_dir, t_l[j], k > start_l_k[j],
#if TZ_LOD
                        tz_lod_step_before(K, levels, k, step),
#else
                        level_step, /* one level: every sample's distance to the one before */
#endif
                        lane_last, lane_inv, surface);
                    for (int c = 0; c < 3; ++c) iso_rgb_l[l][c][j] = surface[c];
                }
                tau[l] = select(tau[l], (float8)0.0f, crossing);
                continue;
            }
            if (modes[l] == TZ_MODE_MIP) {
                on &= mip_max[l] < 1.0f;
                if (skip_empty && tz_any(on)) {
                    /* A cell whose vertices all lie at or below the running maximum cannot
                     * raise it (trilinear values stay within their vertices'). */
                    float8 top = v[0];
                    for (int n = 1; n < 8; ++n) top = fmax(top, v[n]);
                    on &= tz_window8(top, low, high) > mip_max[l];
                }
            }
            if (!tz_any(on)) continue;
            global const float* table = tables + ch->lut_offset;

            /* Classification, as raycast.cl: homogeneous cells from one vertex, the rest by
             * the scene's classification order. */
            float8 step_alpha = 0.0f, u = 0.0f;
            if (any_general) {
                if (params->classification == TZ_PRE_CLASSIFICATION) {
                    float8 a8[8];
                    for (int n = 0; n < 8; ++n) a8[n] = tz_lookup8(table, ch->lut_size, tz_window8(v[n], low, high));
                    step_alpha = tz_interpolate8(a8, weights);
                    if (ch->color_ramp) u = tz_window8(tz_interpolate8(v, weights), low, high);
                } else {
                    u = tz_window8(tz_interpolate8(v, weights), low, high);
                    step_alpha = tz_lookup8(table, ch->lut_size, u);
                }
            }
            if (any_homogeneous) {
                const float8 u_flat = tz_window8(v[0], low, high);
                u = select(u, u_flat, homogeneous);
                step_alpha = select(step_alpha, tz_lookup8(table, ch->lut_size, u_flat), homogeneous);
            }
            step_alpha = select((float8)0.0f, step_alpha, on);
            if (top_shift > 0) {
                /* tz_lod_alpha, lane by lane: the same squarings. */
                float8 transmit = 1.0f - step_alpha;
                for (int i = 0; i < top_shift; ++i) transmit = select(transmit, transmit * transmit, (int8)i < (int8)shift);
                step_alpha = select(step_alpha, 1.0f - transmit, (int8)shift > 0);
            }
            const int8 visible = step_alpha > 0.0f;
            if (modes[l] == TZ_MODE_MIP) {
                /* The opacity table gates which samples count. */
                mip_max[l] = select(mip_max[l], fmax(mip_max[l], u), visible);
                continue;
            }
            if (!tz_any(visible)) continue;

            /* tz_phong, lane by lane; a homogeneous cell has no gradient, hence no normal. */
            float8 factor = 1.0f, spec = 0.0f;
            if (params->shading && modes[l] == TZ_MODE_COMPOSITE) { /* additive: unshaded */
                float8 grad[3];
                tz_gradient8(v, frac[0], frac[1], frac[2], grad);
                for (int a = 0; a < 3; ++a) grad[a] = select(grad[a] * gradient_scale[a], (float8)0.0f, homogeneous);
                const float8 len2 = grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2];
                const int8 has_normal = len2 > 1e-20f;
                const float8 inv_len = 1.0f / sqrt(select((float8)1.0f, len2, has_normal));
                const float8 cos_theta =
                    fmin(fabs((grad[0] * dir[0] + grad[1] * dir[1] + grad[2] * dir[2]) * inv_len), 1.0f);
                factor = select((float8)(params->ambient + params->diffuse), params->ambient + params->diffuse * cos_theta,
                                has_normal);
                /* Lanes below the floor (tz_phong) take 0, and their power is taken of 0: a
                 * subnormal in any lane would cost the whole instruction an assist. */
                const int8 highlight = has_normal & (cos_theta >= params->specular_floor);
                const float8 power = tz_pow_int8(select((float8)0.0f, cos_theta, highlight), params->shininess);
                spec = select((float8)0.0f, params->specular * power, highlight);
            }
            float8 color[3] = {ch->color[0], ch->color[1], ch->color[2]};
            if (ch->color_ramp) {
                /* tz_lookup_color */
                global const float* ramp = color_tables + 3 * ch->lut_offset;
                const float8 f = u * (float)(ch->lut_size - 1);
                const int8 i = clamp(convert_int8(f), 0, ch->lut_size - 2);
                const float8 w = f - convert_float8(i);
                for (int c = 0; c < 3; ++c)
                    color[c] = tz_gather_float(ramp, 3 * i + c) * (1.0f - w) + tz_gather_float(ramp, 3 * (i + 1) + c) * w;
            }
            for (int c = 0; c < 3; ++c) rgb[3 * l + c] = color[c] * factor + spec;
            if (modes[l] == TZ_MODE_ADDITIVE) {
                for (int c = 0; c < 3; ++c) composite[3 * l + c] += select((float8)0.0f, rgb[3 * l + c] * step_alpha, visible);
                continue;
            }
            alpha[l] = step_alpha;
        }

        /* tz_composite_sample, lane by lane. */
        float8 alpha_sum = 0.0f;
        for (int l = 0; l < TZ_CHANNELS; ++l) alpha_sum += alpha[l];
        if (tz_any(alpha_sum > 0.0f)) {
            const float8 inv_sum = 1.0f / alpha_sum;
            #pragma unroll
            for (int l = 0; l < TZ_CHANNELS; ++l) {
                const int8 adds = alpha[l] > 0.0f;
                const float8 weight = alpha[l] * tau[l];
                const float8 percentage = alpha[l] * inv_sum;
                for (int c = 0; c < 3; ++c) {
                    const float8 contribution = rgb[3 * l + c] * weight;
                    composite[3 * l + c] = select(composite[3 * l + c], composite[3 * l + c] + contribution, adds);
                    combined[c] = select(combined[c], combined[c] + contribution * percentage, adds);
                }
                tau[l] = select(tau[l], tau[l] * (1.0f - alpha[l]), adds);
            }
        }
        /* tz_channel_done for every channel, lane by lane: a lane stops when all are. */
        int8 done = -1;
        #pragma unroll
        for (int l = 0; l < TZ_CHANNELS; ++l) {
            if (modes[l] == TZ_MODE_COMPOSITE) done &= termination > 0.0f ? tau[l] < termination : (int8)0;
            else if (modes[l] == TZ_MODE_ISO) done &= tau[l] == 0.0f;
            else if (modes[l] == TZ_MODE_MIP) done &= mip_max[l] >= 1.0f;
            else done = 0;
        }
        live &= ~done;
#if !TZ_LOD
        ++k;
#endif
    }

    const float background[3] = {params->background[0], params->background[1], params->background[2]};
    if (!any_other_mode) {
        /* Composite channels alone: tz_ray_coverage and tz_composite_background for the eight
         * lanes at once, then the stores (lane by lane, this tail took 11 % of a coloc frame). */
        float8 coverage = 0.0f, min_tau = 1.0f;
        for (int l = 0; l < TZ_CHANNELS; ++l) {
            coverage = fmax(coverage, 1.0f - tau[l]);
            min_tau = fmin(min_tau, tau[l]);
            for (int c = 0; c < 3; ++c) composite[3 * l + c] += background[c] * tau[l];
        }
        for (int c = 0; c < 3; ++c) combined[c] += background[c] * min_tau;
        for (int l = 0; l < TZ_CHANNELS; ++l)
            tz_store_rgb8(channel_images + 3 * l * plane, out, composite[3 * l], composite[3 * l + 1], composite[3 * l + 2]);
        tz_store_rgb8(combined_image, out, combined[0], combined[1], combined[2]);
        if (pixel_count > 0) {
            float coverage_l[TZ_LANES];
            vstore8(coverage, 0, coverage_l);
            for (int j = 0; j < TZ_LANES; ++j)
                if (out[j] >= 0) opacity_image[out[j]] = coverage_l[j];
        }
        return;
    }
    /* The other modes: tz_combine_modes, tz_ray_coverage and tz_composite_background lane by lane. */
    float tau_l[TZ_CHANNELS][TZ_LANES], composite_l[3 * TZ_CHANNELS][TZ_LANES], combined_l[3][TZ_LANES];
    float mip_l[TZ_CHANNELS][TZ_LANES];
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        vstore8(tau[l], 0, tau_l[l]);
        vstore8(mip_max[l], 0, mip_l[l]);
        for (int c = 0; c < 3; ++c) vstore8(composite[3 * l + c], 0, composite_l[3 * l + c]);
    }
    for (int c = 0; c < 3; ++c) vstore8(combined[c], 0, combined_l[c]);
    for (int j = 0; j < TZ_LANES; ++j) {
        if (out[j] < 0) continue;
        float lane_tau[TZ_MAX_CHANNELS], lane_composite[3 * TZ_MAX_CHANNELS], lane_combined[3];
        for (int l = 0; l < TZ_CHANNELS; ++l) {
            lane_tau[l] = tau_l[l][j];
            for (int c = 0; c < 3; ++c) lane_composite[3 * l + c] = composite_l[3 * l + c][j];
        }
        for (int c = 0; c < 3; ++c) lane_combined[c] = combined_l[c][j];
        if (any_other_mode) {
            float lane_depth[TZ_MAX_CHANNELS];
            for (int l = 0; l < TZ_CHANNELS; ++l) {
                lane_depth[l] = iso_depth_l[l][j];
                if (modes[l] == TZ_MODE_MIP) tz_mip_color(&params->channels[l], color_tables, mip_l[l][j], lane_composite + 3 * l);
                if (modes[l] == TZ_MODE_ISO && lane_depth[l] < 1e29f)
                    for (int c = 0; c < 3; ++c) lane_composite[3 * l + c] = iso_rgb_l[l][c][j];
            }
            tz_combine_modes(TZ_CHANNELS, modes, lane_composite, lane_depth, lane_combined);
        }
        const float coverage = tz_ray_coverage(TZ_CHANNELS, modes, lane_tau, lane_composite);
        tz_composite_background(TZ_CHANNELS, background, lane_tau, lane_composite, lane_combined);
        for (int l = 0; l < TZ_CHANNELS; ++l)
            for (int c = 0; c < 3; ++c) channel_images[(l * plane + out[j]) * 3 + c] = lane_composite[3 * l + c];
        for (int c = 0; c < 3; ++c) combined_image[out[j] * 3 + c] = lane_combined[c];
        if (pixel_count > 0) opacity_image[out[j]] = coverage;
    }
}
