/* raycast_packet.cl — the ray casting kernel for CPU devices: a packet of 8 or 16 rays per
 * work-item (TZ_LANES), the rays in the lanes of OpenCL's 8- or 16-wide vector types.
 *
 * Why a second kernel: on a CPU, PoCL runs a work-group's work-items as iterations of a loop and
 * vectorises that loop only where all work-items take the same path. In raycast.cl every ray's
 * sample loop has its own trip count (its own entry, exit, jumps and termination), so each ray
 * runs in scalar code. Here the sample loop belongs to the packet: the lanes step together,
 * each lane masked off once its ray has left the volume or terminated, and the per-sample
 * arithmetic is written in floatL/intL, which PoCL compiles to AVX2/AVX-512 instructions. (Lane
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
 * Rays of a packet are neighbours, 4 × 2 or 4 × 4 pixels, so they mostly agree on cells and jumps.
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

/* Rays per packet: 8 (float8, one AVX2 register) or 16 (float16, one AVX-512 register). The host
 * takes 16 where the device prefers 16-wide floats: on an AVX-512 CPU, with the vertex gathers
 * (tz_read_vertexL), 0.79–0.94× the frame of 8 lanes, the same pixels; on AVX2 a float16 is two
 * registers and the 24 vertex vectors would not fit (docs/performance.md, "Sixteen lanes and
 * AVX-512 gathers"). floatL, intL and uintL are the lane vectors, and a helper's L suffix says it
 * works on them. */
#ifndef TZ_LANES
#define TZ_LANES 8
#endif
#define TZ_CAT_(a, b) a##b
#define TZ_CAT(a, b) TZ_CAT_(a, b)
typedef TZ_CAT(float, TZ_LANES) floatL;
typedef TZ_CAT(int, TZ_LANES) intL;
typedef TZ_CAT(uint, TZ_LANES) uintL;
#define convert_floatL TZ_CAT(convert_float, TZ_LANES)
#define convert_intL TZ_CAT(convert_int, TZ_LANES)
#define as_uintL TZ_CAT(as_uint, TZ_LANES)
#define as_intL TZ_CAT(as_int, TZ_LANES)
#define vloadL TZ_CAT(vload, TZ_LANES)
#define vstoreL TZ_CAT(vstore, TZ_LANES)
/* F(j) for each lane j, comma-separated, j in hexadecimal as OpenCL's .sj names the lanes. */
#if TZ_LANES == 8
#define TZ_EACH_LANE(F) F(0), F(1), F(2), F(3), F(4), F(5), F(6), F(7)
#elif TZ_LANES == 16
#define TZ_EACH_LANE(F) F(0), F(1), F(2), F(3), F(4), F(5), F(6), F(7), F(8), F(9), F(a), F(b), F(c), F(d), F(e), F(f)
#else
#error "TZ_LANES is 8 or 16"
#endif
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
 * ones two (at most 8 channels: 4 words). The lanes' voxels are moved into lanes word by word,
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

/* One vertex of every lane, all channels, from channel-interleaved voxels: `at` is each lane's
 * voxel in samples from p; where `take`, values[l][n] becomes channel l's sample.
 * Sixteen lanes on AVX-512 read each word of the sixteen voxels with one gather
 * (vpgatherdd): 0.84–0.89× the frame of the loads and inserts on a Zen 4 (AVX2's 8-lane
 * gathers gained nothing on Zen 3 or Zen 4, nor did gathers for the tables and the cell bytes;
 * docs/performance.md, "Sixteen lanes"). A gather's indices are signed 32-bit: from p + 2^31
 * samples, at − 2^31 reaches all 2^32 of the kernels' samples. */
#if TZ_LANES == 16 && defined(__AVX512F__)
#define TZ_GATHER_VOXELS 1
#else
#define TZ_GATHER_VOXELS 0
#endif
inline void tz_read_vertexL(global const TZ_SAMPLE_T* p, uintL at, intL take, int n,
                            floatL values[TZ_CHANNELS][8]) {
    uintL words[4];
#if TZ_GATHER_VOXELS
    const intL from_middle = as_intL(at ^ 0x80000000u);
    const size_t middle = (size_t)p + ((size_t)1 << 31) * sizeof(TZ_SAMPLE_T);
    #pragma unroll
    for (int w = 0; w < 4; ++w)
        words[w] = w < TZ_VOXEL_WORDS ? as_uintL(__builtin_ia32_gathersiv16si((intL)0, (const void*)(middle + 4 * w),
                                                                               from_middle, (ushort)0xffff,
                                                                               (int)sizeof(TZ_SAMPLE_T)))
                                      : (uintL)0u;
#else
#define TZ_READ_WORDS(j) b##j = tz_voxel_words(p + at.s##j)
    const uint4 TZ_EACH_LANE(TZ_READ_WORDS);
#define TZ_WORD_X(j) b##j.x
#define TZ_WORD_Y(j) b##j.y
#define TZ_WORD_Z(j) b##j.z
#define TZ_WORD_W(j) b##j.w
    words[0] = (uintL)(TZ_EACH_LANE(TZ_WORD_X));
    words[1] = TZ_VOXEL_WORDS > 1 ? (uintL)(TZ_EACH_LANE(TZ_WORD_Y)) : (uintL)0u;
    words[2] = TZ_VOXEL_WORDS > 2 ? (uintL)(TZ_EACH_LANE(TZ_WORD_Z)) : (uintL)0u;
    words[3] = TZ_VOXEL_WORDS > 3 ? (uintL)(TZ_EACH_LANE(TZ_WORD_W)) : (uintL)0u;
#endif
    const uint mask = (1u << TZ_SAMPLE_BITS) - 1u;
    #pragma unroll
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        const int bit = l * TZ_SAMPLE_BITS;
        const floatL fetched = convert_floatL((words[bit / 32] >> (uint)(bit % 32)) & mask);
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

/* raycast.cl's empty-space jump, in samples, for the lanes' free radii. */
#define TZ_JUMP_L(free_cells, unit, step) (convert_intL(ceil(convert_floatL(free_cells) * (unit) / (step))) - 1)

/* Per-lane reads: p[i] for each lane's index. Lanes masked off must pass a valid index (0). */
#define TZ_AT(j) p[i.s##j]
#define TZ_INT_AT(j) (int)p[i.s##j]
inline floatL tz_gather_float(global const float* p, intL i) { return (floatL)(TZ_EACH_LANE(TZ_AT)); }
inline intL tz_gather_uchar(global const uchar* p, intL i) { return (intL)(TZ_EACH_LANE(TZ_AT)); }
inline intL tz_gather_uint(global const uint* p, intL i) { return (intL)(TZ_EACH_LANE(TZ_INT_AT)); }

/* any() of a lane mask without branches: PoCL's any() tests the lanes one by one, each test a
 * branch that depends on the data (measured: docs/performance.md). */
inline int tz_any(intL v) {
#if TZ_LANES == 16
    const int8 h = v.lo | v.hi;
    const int4 a = h.lo | h.hi;
#else
    const int4 a = v.lo | v.hi;
#endif
    const int2 b = a.lo | a.hi;
    return (b.x | b.y) < 0;
}

inline int tz_min_lane(intL v) {
#if TZ_LANES == 16
    const int8 h = min(v.lo, v.hi);
    const int4 a = min(h.lo, h.hi);
#else
    const int4 a = min(v.lo, v.hi);
#endif
    const int2 b = min(a.lo, a.hi);
    return min(b.x, b.y);
}

inline int tz_max_lane(intL v) {
#if TZ_LANES == 16
    const int8 h = max(v.lo, v.hi);
    const int4 a = max(h.lo, h.hi);
#else
    const int4 a = max(v.lo, v.hi);
#endif
    const int2 b = max(a.lo, a.hi);
    return max(b.x, b.y);
}

/* tz_intersect_slabs' step for one axis, the lanes' rays from one origin: narrows [t0, t1] to the
 * slab [lo, hi]; a ray parallel to it stays as it is, or misses (hit cleared) outside it. */
inline void tz_slabL(float origin, floatL dir, float lo, float hi, floatL* t0, floatL* t1, intL* hit) {
    const intL parallel = dir == 0.0f;
    if (origin < lo || origin > hi) *hit &= ~parallel;
    const floatL inv = 1.0f / dir;
    const floatL ta = (lo - origin) * inv, tb = (hi - origin) * inv;
    const intL swap = ta > tb;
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
inline void tz_store_rgb8(global float* image, const int at[8], float8 r, float8 g, float8 b) {
    if (at[0] >= 0 && at[7] == at[0] + 7) {
        /* Eight consecutive pixels (an adaptive pass's list): 24 floats in a row. */
        global float* p = image + 3 * at[0];
        vstore8(tz_pick8(r, g, b, (uint8)(0, 8, 16, 1, 9, 17, 2, 10)), 0, p);
        vstore8(tz_pick8(r, g, b, (uint8)(18, 3, 11, 19, 4, 12, 20, 5)), 1, p);
        vstore8(tz_pick8(r, g, b, (uint8)(13, 21, 6, 14, 22, 7, 15, 23)), 2, p);
        return;
    }
#if TZ_PACKET_COLUMNS == 4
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
    float r_l[8], g_l[8], b_l[8];
    vstore8(r, 0, r_l);
    vstore8(g, 0, g_l);
    vstore8(b, 0, b_l);
    for (int j = 0; j < 8; ++j)
        if (at[j] >= 0) vstore3((float3)(r_l[j], g_l[j], b_l[j]), at[j], image);
}

/* The lanes' RGB: sixteen lanes as two halves of eight (two rows of four pixels each, or eight
 * consecutive entries of a list). */
inline void tz_store_rgbL(global float* image, const int at[TZ_LANES], floatL r, floatL g, floatL b) {
#if TZ_LANES == 16
    tz_store_rgb8(image, at, r.lo, g.lo, b.lo);
    tz_store_rgb8(image, at + 8, r.hi, g.hi, b.hi);
#else
    tz_store_rgb8(image, at, r, g, b);
#endif
}

/* tz_lod_shift for the lanes' levels (a lane not yet on a level, -1, counts as level 0). */
inline intL tz_lod_shiftL(intL level) {
    return select((intL)0, level + 1, level > 0);
}

/* tz_jitter for the lanes' pixels: the same integer hash, lane by lane. */
inline floatL tz_jitterL(intL x, intL y) {
    uintL h = as_uintL(x) * 0x8da6b343u + as_uintL(y) * 0xd8163841u + 0x9e3779b9u;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return convert_floatL(h >> 8) * (1.0f / 16777216.0f);
}

/* tz_locate for every lane: each lane's cell (clamped to the grid's last) and place in it. */
inline void tz_locateL(const floatL og[3], const floatL dg[3], floatL t, const intL last_cell[3], intL cell[3],
                       floatL frac[3]) {
    #pragma unroll
    for (int a = 0; a < 3; ++a) {
        const floatL g = og[a] + t * dg[a];
        cell[a] = clamp(convert_intL(g), (intL)0, last_cell[a]);
        frac[a] = fmin(fmax(g - convert_floatL(cell[a]), 0.0f), 1.0f);
    }
}

/* E3 and E4 for every lane (tz_interpolate, tz_trilinear_gradient). */
inline floatL tz_interpolateL(const floatL v[8], const floatL w[8]) {
    return v[0] * w[0] + v[1] * w[1] + v[2] * w[2] + v[3] * w[3] + v[4] * w[4] + v[5] * w[5] +
           v[6] * w[6] + v[7] * w[7];
}

inline void tz_gradientL(const floatL v[8], floatL x, floatL y, floatL z, floatL g[3]) {
    g[0] = (1.0f - y) * (v[1] - v[0] + z * (v[4] - v[3] + v[0] - v[1])) +
           y * (v[6] - v[2] + z * (v[7] - v[5] + v[2] - v[6]));
    g[1] = (1.0f - x) * (v[2] - v[0] + z * (v[5] - v[3] + v[0] - v[2])) +
           x * (v[6] - v[1] + z * (v[7] - v[4] + v[1] - v[6]));
    g[2] = (1.0f - x) * (v[3] - v[0] + y * (v[5] - v[2] + v[0] - v[3])) +
           x * (v[4] - v[1] + y * (v[7] - v[6] + v[1] - v[4]));
}

inline floatL tz_windowL(floatL value, float low, float high) {
    return fmin(fmax((value - low) / (high - low), 0.0f), 1.0f);
}

/* tz_lookup for every lane; u in [0, 1]. */
inline floatL tz_lookupL(global const float* table, int size, floatL u) {
    const floatL f = u * (float)(size - 1);
    const intL i = clamp(convert_intL(f), 0, size - 2);
    const floatL w = f - convert_floatL(i);
    /* Entries i and i + 1 of each lane in one read. */
#define TZ_ENTRIES(j) e##j = vload2(0, table + i.s##j)
#define TZ_BELOW(j) e##j.x
#define TZ_ABOVE(j) e##j.y
    const float2 TZ_EACH_LANE(TZ_ENTRIES);
    const floatL below = (floatL)(TZ_EACH_LANE(TZ_BELOW));
    const floatL above = (floatL)(TZ_EACH_LANE(TZ_ABOVE));
    return below * (1.0f - w) + above * w;
}

/* tz_pow_int for every lane: the same multiplications in the same order. */
inline floatL tz_pow_intL(floatL x, int n) {
    floatL result = 1.0f;
    while (n > 0) {
        if (n & 1) result *= x;
        n >>= 1;
        if (n > 0) x *= x;
    }
    return result;
}

/* The arguments are raycast.cl's (TZ_RAYCAST_ARGUMENTS), so the host drives both kernels alike.
 * Work-item (gx, gy) casts a packet of TZ_PACKET_COLUMNS × TZ_PACKET_ROWS pixels at column
 * TZ_PACKET_COLUMNS·gx and row TZ_PACKET_ROWS·gy (frame mode), or entries TZ_LANES·gx + j of the
 * pixel list (adaptive sampling's passes). */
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
    /* Ray set-up, all lanes at once: done lane by lane it took 14 % of a coloc frame
     * (docs/performance.md). The shared scalar functions' formulas (tz_ray_direction,
     * tz_intersect_slabs, tz_clip_interval, tz_jitter, tz_first_sample, tz_grid_ray), operation
     * for operation, so the rays are the same. */
    intL px, py, out_lanes;
    if (pixel_count > 0) {
        int x_l[TZ_LANES], y_l[TZ_LANES], o_l[TZ_LANES];
        for (int j = 0; j < TZ_LANES; ++j) {
            const int i = first + j;
            const uint packed = i < pixel_count ? pixel_list[i] : 0u;
            x_l[j] = (int)(packed & 0xffffu);
            y_l[j] = (int)(packed >> 16);
            o_l[j] = i < pixel_count ? i : -1;
        }
        px = vloadL(0, x_l);
        py = vloadL(0, y_l);
        out_lanes = vloadL(0, o_l);
    } else {
#define TZ_LANE_NUMBER(j) 0x##j
        const intL lane = (intL)(TZ_EACH_LANE(TZ_LANE_NUMBER));
        px = TZ_PACKET_COLUMNS * (int)get_global_id(0) + lane % TZ_PACKET_COLUMNS;
        py = TZ_PACKET_ROWS * (int)get_global_id(1) + lane / TZ_PACKET_COLUMNS;
        out_lanes = select((intL)-1, py * camera.width + px, (px < camera.width) & (py < camera.height));
    }
    vstoreL(out_lanes, 0, out);
    plane = pixel_count > 0 ? pixel_count : camera.width * camera.height;
    floatL dir[3];
    {
        const floatL sx = 2.0f * (convert_floatL(px) + 0.5f) / (float)camera.width - 1.0f;
        const floatL sy = 1.0f - 2.0f * (convert_floatL(py) + 0.5f) / (float)camera.height;
        floatL len2 = 0.0f;
        for (int a = 0; a < 3; ++a) {
            dir[a] = camera.forward[a] + sx * camera.right[a] + sy * camera.up[a];
            len2 += dir[a] * dir[a];
        }
        const floatL inv_len = 1.0f / sqrt(len2);
        for (int a = 0; a < 3; ++a) dir[a] *= inv_len;
    }
    floatL t_enter = -1e30f, t_box_exit = 1e30f, t_low = -1e30f, t_high = 1e30f;
    intL hit = -1, kept = -1;
    for (int a = 0; a < 3; ++a) {
        tz_slabL(origin[a], dir[a], 0.0f, box_max[a], &t_enter, &t_box_exit, &hit);
        tz_slabL(origin[a], dir[a], crop_min[a], crop_max[a], &t_low, &t_high, &kept);
    }
    hit &= (t_enter <= t_box_exit) & (t_box_exit >= 0.0f);
    kept &= t_low <= t_high;
    for (int i = 0; i < params->clip_plane_count; ++i) {
        const float* q = planes + 4 * i;
        const float at_origin = q[0] * origin[0] + q[1] * origin[1] + q[2] * origin[2] + q[3];
        const floatL rate = q[0] * dir[0] + q[1] * dir[1] + q[2] * dir[2];
        if (at_origin < 0.0f) kept &= rate != 0.0f; /* parallel, on the removed side */
        const floatL t_plane = -at_origin / rate;
        t_low = select(t_low, fmax(t_low, t_plane), rate > 0.0f);
        t_high = select(t_high, fmin(t_high, t_plane), rate < 0.0f);
    }
    kept &= t_low <= t_high;
    intL live = hit & kept & (out_lanes >= 0); /* -1: still sampling (inside the volume, not terminated) */
    const floatL t_start = fmax(t_enter, 0.0f) + (params->jitter ? tz_jitterL(px, py) * step : (floatL)0.0f);
    const floatL t_exit = fmin(t_box_exit, t_high);
    intL first_k = select((intL)0, convert_intL(ceil((t_low - t_start) / step)), t_low > t_start);
#if !TZ_LOD
    /* In the level's samples: the ray begins on it at k_first rounded up (tz_lod_starts). */
    first_k = (first_k + (1 << shift) - 1) >> shift;
#endif
    const intL k_first = select((intL)0x7fffffff, first_k, live); /* each lane's first sample (clipping) */
    float og_l[3][TZ_LANES], dg_l[3][TZ_LANES], dir_l[3][TZ_LANES];
    for (int a = 0; a < 3; ++a) vstoreL(dir[a], 0, dir_l[a]);
#if TZ_LOD
    /* Level of detail (tz_lod_starts): each lane's first sample index per level. */
    const int levels = params->lod_levels > 1 ? params->lod_levels : 1;
    const float theta = tz_pixel_angle(&camera);
    int K_l[TZ_MAX_LOD_LEVELS][TZ_LANES];
    {
        float start_l[TZ_LANES];
        int first_l[TZ_LANES];
        vstoreL(t_start, 0, start_l);
        vstoreL(select((intL)0, k_first, live), 0, first_l);
        for (int j = 0; j < TZ_LANES; ++j) {
            int K[TZ_MAX_LOD_LEVELS];
            tz_lod_starts(levels, params->lod_scale_um, theta, start_l[j], step, first_l[j], K);
            for (int l = 0; l < TZ_MAX_LOD_LEVELS; ++l) K_l[l][j] = K[l];
        }
    }
    intL K_lanes[TZ_MAX_LOD_LEVELS];
    for (int l = 0; l < TZ_MAX_LOD_LEVELS; ++l) K_lanes[l] = vloadL(0, K_l[l]);
#endif
    floatL og[3], dg[3];
    for (int a = 0; a < 3; ++a) {
#if TZ_LOD
        og[a] = 0.0f; /* set per lane with its level */
        dg[a] = 0.0f;
#else
        /* Rays in the level's grid (tz_grid_ray); the per-lane copies are the iso surfaces'. */
        og[a] = origin[a] / grid_spacing[a];
        dg[a] = dir[a] / grid_spacing[a];
        vstoreL(og[a], 0, og_l[a]);
        vstoreL(dg[a], 0, dg_l[a]);
#endif
    }
#if TZ_BRICK_CACHE
    /* Level 0 at full resolution (the cache's grid), as raycast.cl. */
    const float spacing0[3] = {cache->spacing_um[0], cache->spacing_um[1], cache->spacing_um[2]};
    floatL og0[3], dg0[3];
    intL last_cell0[3];
    float inv_spacing0[3];
    for (int a = 0; a < 3; ++a) {
        og0[a] = origin[a] / spacing0[a];
        dg0[a] = dir[a] / spacing0[a];
        last_cell0[a] = cache->cells[a] - 1;
        inv_spacing0[a] = 1.0f / spacing0[a];
    }
    const int E = TZ_CACHE_BRICK_EDGE, A = TZ_CACHE_SLOT_EDGE;
    /* Per lane: the brick last entered, the channels that may show in it, its slot. */
    intL cached_brick = -1, brick_channels = 0, brick_slot = (intL)(int)TZ_NOT_RESIDENT;
#endif
    floatL tau[TZ_CHANNELS], composite[3 * TZ_CHANNELS], combined[3];
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        tau[l] = 1.0f;
        composite[3 * l] = composite[3 * l + 1] = composite[3 * l + 2] = 0.0f;
    }
    combined[0] = combined[1] = combined[2] = 0.0f;
    /* The other modes' state (TZ_MODE_*): MIP maxima; iso surfaces met, lane by lane. */
    int modes[TZ_MAX_CHANNELS];
    int any_other_mode = 0;
    floatL mip_max[TZ_CHANNELS];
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
    intL level = -1;
    intL shift = 0;    /* each lane's tz_lod_shift(level): its samples are every 2^shift-th index */
    int top_shift = 0; /* the largest shift among the lanes: opacity needs that many squarings */
    uintL voxel_offset = 0u, voxel_stride = 1u, channel_stride = 1u, brick_row = 0u, brick_slab = 0u;
    intL cells_x = 1, cells_y = 1, cell_offset = 0, table_g = 0, table_h = 0, table_i = 0, last_cell[3];
    floatL inv_spacing[3], level_step = step, unit = 1.0f;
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
    intL cached_cell = -1;
    intL homogeneous = 0;
    floatL values[TZ_CHANNELS][8];
    for (int l = 0; l < TZ_CHANNELS; ++l)
        for (int n = 0; n < 8; ++n) values[l][n] = 0.0f;

    /* Each lane's next sample index (an element of its set S, tz_lod_next); the packet
     * visits the smallest over its live lanes, and the lanes whose next sample it is take it. */
#if TZ_LOD
    intL next = K_lanes[0]; /* k_first, or where the lane begins on a coarser level */
#else
    /* One level: S is every 2^shift-th sample index, and the lanes step together (one k, in
     * the level's samples). */
    int k = tz_min_lane(k_first);
#endif
    for (;;) {
#if TZ_LOD
        if (!tz_any(live)) break;
        const int k = tz_min_lane(select((intL)0x7fffffff, next, live));
        const floatL t = t_start + (float)k * step;
        const intL at = live & (next == (intL)k);
        live &= ~(at & (t > t_exit));
        const intL here = at & live;
        if (!tz_any(here)) continue;
        const intL located = here;
#else
        const floatL t = t_start + (float)(k << shift) * step; /* the multi-level kernel's t, bit for bit */
        live &= t <= t_exit;
        if (!tz_any(live)) break;
        const intL started = (intL)k >= k_first; /* past the lane's clipped start */
        const intL here = live & started;
        const intL located = live; /* a lane before its start still reads its cell's free radius */
#endif

#if TZ_LOD
        /* tz_lod_level, lane by lane: the count of levels whose first sample is at or before k
         * (K is non-decreasing). */
        intL lev = 0;
        for (int l = 1; l < levels; ++l) lev -= (intL)k >= K_lanes[l];
        const intL changed = here & (lev != level);
        if (tz_any(changed)) {
            int changed_l[TZ_LANES], lev_l[TZ_LANES];
            vstoreL(changed, 0, changed_l);
            vstoreL(lev, 0, lev_l);
            uint voff_l[TZ_LANES], vs_l[TZ_LANES], cs_l[TZ_LANES], row_l[TZ_LANES], slab_l[TZ_LANES];
            int cx_l[TZ_LANES], cy_l[TZ_LANES], coff_l[TZ_LANES];
            int tg_l[TZ_LANES], th_l[TZ_LANES], ti_l[TZ_LANES], last_l[3][TZ_LANES];
            float inv_l[3][TZ_LANES], step_l[TZ_LANES], unit_l[TZ_LANES];
            vstoreL(voxel_offset, 0, voff_l);
            vstoreL(voxel_stride, 0, vs_l);
            vstoreL(channel_stride, 0, cs_l);
            vstoreL(cells_x, 0, cx_l);
            vstoreL(cells_y, 0, cy_l);
            vstoreL(cell_offset, 0, coff_l);
            vstoreL(table_g, 0, tg_l);
            vstoreL(table_h, 0, th_l);
            vstoreL(table_i, 0, ti_l);
            vstoreL(brick_row, 0, row_l);
            vstoreL(brick_slab, 0, slab_l);
            vstoreL(level_step, 0, step_l);
            vstoreL(unit, 0, unit_l);
            for (int a = 0; a < 3; ++a) {
                vstoreL(last_cell[a], 0, last_l[a]);
                vstoreL(inv_spacing[a], 0, inv_l[a]);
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
            shift = tz_lod_shiftL(level);
            top_shift = tz_max_lane(shift);
            voxel_offset = vloadL(0, voff_l);
            voxel_stride = vloadL(0, vs_l);
            channel_stride = vloadL(0, cs_l);
            cells_x = vloadL(0, cx_l);
            cells_y = vloadL(0, cy_l);
            cell_offset = vloadL(0, coff_l);
            table_g = vloadL(0, tg_l);
            table_h = vloadL(0, th_l);
            table_i = vloadL(0, ti_l);
            brick_row = vloadL(0, row_l);
            brick_slab = vloadL(0, slab_l);
            level_step = vloadL(0, step_l);
            unit = vloadL(0, unit_l);
            for (int a = 0; a < 3; ++a) {
                og[a] = vloadL(0, og_l[a]);
                dg[a] = vloadL(0, dg_l[a]);
                inv_spacing[a] = vloadL(0, inv_l[a]);
                last_cell[a] = vloadL(0, last_l[a]);
            }
        }
#endif
        /* (Casts to intL below: a no-op for TZ_LOD's per-lane values, a splat of the scalars.) */
        const intL stride = (intL)1 << (intL)shift;

#if TZ_BRICK_CACHE
        /* raycast.cl's brick step, lane by lane: level 0's cell and brick; the brick's channels
         * and slot when the lane enters it, and a mark that the frame wanted it. */
        intL cell0[3];
        floatL frac0[3];
        tz_locateL(og0, dg0, t, last_cell0, cell0, frac0);
        const intL brick_x = cell0[0] / E, brick_y = cell0[1] / E, brick_z = cell0[2] / E;
        const intL brick = (brick_z * cache->bricks[1] + brick_y) * cache->bricks[0] + brick_x;
        const intL new_brick = here & (brick != cached_brick);
        if (tz_any(new_brick)) {
            const intL safe_brick = select((intL)0, brick, new_brick);
            brick_channels = select(brick_channels, tz_gather_uchar(brick_masks, safe_brick), new_brick);
            brick_slot = select(brick_slot, tz_gather_uint(page_table, safe_brick), new_brick);
            cached_brick = select(cached_brick, brick, new_brick);
            /* What the frame touched: the host makes these resident for the next pass. */
            int mark_l[TZ_LANES], brick_l[TZ_LANES];
            vstoreL(new_brick & (brick_channels != 0), 0, mark_l);
            vstoreL(brick, 0, brick_l);
            for (int j = 0; j < TZ_LANES; ++j)
                if (mark_l[j]) wanted_bricks[brick_l[j]] = (uchar)1;
        }
        const intL empty_brick = here & (brick_channels == 0);
        if (skip_empty && tz_any(empty_brick)) {
            /* A lane in a brick no channel shows in goes on to the brick's far side, as
             * raycast.cl (the last sample before the exit, less one); the packet advances by the
             * smallest step of its live lanes, a lane that samples here taking none. */
            floatL exit = 1e30f;
            const intL b[3] = {brick_x, brick_y, brick_z};
            #pragma unroll
            for (int a = 0; a < 3; ++a) {
                exit = select(exit, fmin(exit, (convert_floatL((b[a] + 1) * E) - og0[a]) / dg0[a]), dg0[a] > 0.0f);
                exit = select(exit, fmin(exit, (convert_floatL(b[a] * E) - og0[a]) / dg0[a]), dg0[a] < 0.0f);
            }
            const intL before_exit = convert_intL(ceil((exit - t_start) / step)) - 2;
            intL leave_out = select((intL)0, max(before_exit - (intL)k, (intL)0) + 1, empty_brick);
            leave_out = select(max(leave_out, k_first - (intL)k), leave_out, started);
            const int advance = tz_min_lane(select((intL)0x7fffffff, leave_out, live));
            if (advance > 0) {
                k += advance;
                continue;
            }
        }
        /* Lanes whose brick shows: from its slot where resident, else from the stand-in. */
        const intL resident = here & (brick_channels != 0) & (brick_slot != (intL)(int)TZ_NOT_RESIDENT);
        const intL standin = here & (brick_channels != 0) & ~resident;
#endif

        intL cell[3];
        floatL frac[3];
        {
            const intL last[3] = {(intL)last_cell[0], (intL)last_cell[1], (intL)last_cell[2]};
            tz_locateL(og, dg, t, last, cell, frac);
        }
        /* Cells are numbered across the levels (cell_offset), as raycast.cl. */
        const intL index = cell_offset + (cell[2] * cells_y + cell[1]) * cells_x + cell[0];
#if TZ_BRICK_CACHE
        for (int a = 0; a < 3; ++a) frac[a] = select(frac[a], frac0[a], resident);
        /* The stand-in's distance field says nothing of level 0's bricks within its radius: no
         * jump, only the sample is left out (raycast.cl). */
        const intL safe_index = select((intL)0, index, standin);
#else
        const intL safe_index = select((intL)0, index, located); /* valid for idle lanes too */
#endif

        intL active; /* channels that may contribute at each lane's sample */
        intL after = (intL)k + stride; /* each lane's next sample after this one */
#if TZ_BRICK_CACHE
        if (skip_empty) {
            const intL free_cells = tz_gather_uchar(distance_field, safe_index);
            active = select((intL)0, tz_gather_uchar(channel_masks, safe_index), standin & (free_cells == 0));
        } else {
            active = select((intL)0, (intL)all_channels, standin);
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
            intL free_cells, cell_masks = 0;
            if (summary_offset >= 0) {
                const intL block = summary_offset + ((cell[2] >> TZ_SUMMARY_SHIFT) * blocks_y +
                                                     (cell[1] >> TZ_SUMMARY_SHIFT)) * blocks_x +
                                   (cell[0] >> TZ_SUMMARY_SHIFT);
                const intL summary = tz_gather_uchar(block_summaries, select((intL)summary_offset, block, located));
                const intL unknown = located & (summary == 0);
                free_cells = 0;
                cell_masks = summary - 1;
                if (tz_any(unknown)) {
                    free_cells = select((intL)0, tz_gather_uchar(distance_field, safe_index), unknown);
                    cell_masks = select(cell_masks, tz_gather_uchar(channel_masks, safe_index), unknown);
                }
            } else {
                free_cells = tz_gather_uchar(distance_field, safe_index);
            }
#else
            const intL free_cells = tz_gather_uchar(distance_field, safe_index);
#endif
            /* raycast.cl's jump, lane by lane, to the first element of S past it (tz_lod_next). */
#if !TZ_LOD
            /* The packet jumps by the smallest of its live lanes' jumps; a lane before its
             * clipped start takes no sample until then anyway. Where every live lane has
             * started (always, unless clipping moved a start), that is the jump of the smallest
             * free radius, since the jump grows with the radius: one scalar division instead
             * of one per lane. */
            int advance;
            if (!tz_any(live & ~started)) {
                const int smallest = tz_min_lane(select((intL)0x7fffffff, free_cells, live));
                advance = smallest > 0 ? 1 + max((int)ceil((float)smallest * unit / level_step) - 1, 0) : 0;
            } else {
                const intL jump = TZ_JUMP_L(free_cells, unit, level_step);
                intL leave_out = select((intL)0, 1 + max(jump, (intL)0), free_cells > 0);
                leave_out = select(max(leave_out, k_first - (intL)k), leave_out, started);
                advance = tz_min_lane(select((intL)0x7fffffff, leave_out, live));
            }
            if (advance > 0) {
                k += advance;
                continue;
            }
#else
            const intL jump = TZ_JUMP_L(free_cells, unit, level_step);
            const intL jumping = here & (free_cells > 0) & (jump > 0);
            if (tz_any(jumping)) {
                /* tz_lod_jump: not past the start of the lane's next level. */
                intL landed = (intL)k + ((1 + max(jump, (intL)0)) << shift);
                for (int l = 1; l < levels; ++l) landed = select(landed, min(landed, K_lanes[l]), (intL)level + 1 == (intL)l);
                for (int i = 0; i < levels; ++i) {
                    intL l8 = 0;
                    for (int l = 1; l < levels; ++l) l8 -= landed >= K_lanes[l];
                    const intL m = ((intL)1 << tz_lod_shiftL(l8)) - 1;
                    landed = (landed + m) & ~m;
                }
                after = select(after, landed, jumping);
            }
#endif
#if !TZ_LOD
            if (summary_offset < 0) cell_masks = tz_gather_uchar(channel_masks, safe_index);
            active = select((intL)0, cell_masks, here & (free_cells == 0));
#else
            active = select((intL)0, tz_gather_uchar(channel_masks, safe_index), here & (free_cells == 0));
#endif
        } else {
            active = select((intL)0, (intL)all_channels, here);
        }
#endif
#if TZ_LOD
        next = select(next, after, here);
#endif
        const intL sampling = active != 0;
        if (!tz_any(sampling)) {
#if !TZ_LOD
            ++k;
#endif
            continue;
        }

        /* Lanes in a new cell read its flag and the vertex values of every channel (E9). */
#if TZ_BRICK_CACHE
        /* A lane's cell: the stand-in's index, or for a resident lane (negative) level 0's. */
        const intL index0 = (cell0[2] * cache->cells[1] + cell0[1]) * cache->cells[0] + cell0[0];
        const intL cell_key = select(index, -2 - index0, resident);
        const intL entering = sampling & (cell_key != cached_cell);
        const intL from_grid = entering & ~resident;
#else
        const intL cell_key = index;
        const intL entering = sampling & (index != cached_cell);
        const intL from_grid = entering;
#endif
        if (tz_any(entering)) {
            cached_cell = select(cached_cell, cell_key, entering);
#if TZ_BRICK_CACHE
            if (tz_any(from_grid)) /* else every entering lane is resident */
#endif
            {
                /* Unsigned from here: a level's bricked samples may pass 2^31 (up to 2^32). */
                uintL g0, g1, h0, h1, i0, i1;
                if (brick_shift >= 0) {
                    const intL x0 = select((intL)0, cell[0], from_grid), y0 = select((intL)0, cell[1], from_grid),
                               z0 = select((intL)0, cell[2], from_grid);
                    const intL x1 = x0 + 1, y1 = y0 + 1, z1 = z0 + 1;
                    const int b = brick_shift;
                    g0 = as_uintL(((x0 >> b) << (3 * b)) + (x0 & brick_mask));
                    g1 = as_uintL(((x1 >> b) << (3 * b)) + (x1 & brick_mask));
                    h0 = as_uintL(y0 >> b) * (uintL)brick_row + as_uintL((y0 & brick_mask) << b);
                    h1 = as_uintL(y1 >> b) * (uintL)brick_row + as_uintL((y1 & brick_mask) << b);
                    i0 = as_uintL(z0 >> b) * (uintL)brick_slab + as_uintL((z0 & brick_mask) << (2 * b));
                    i1 = as_uintL(z1 >> b) * (uintL)brick_slab + as_uintL((z1 & brick_mask) << (2 * b));
                } else {
                    const intL cx = select((intL)table_g, table_g + cell[0], from_grid);
                    const intL cy = select((intL)table_h, table_h + cell[1], from_grid);
                    const intL cz = select((intL)table_i, table_i + cell[2], from_grid);
                    g0 = as_uintL(tz_gather_uint(brick_tables, cx)), g1 = as_uintL(tz_gather_uint(brick_tables, cx + 1));
                    h0 = as_uintL(tz_gather_uint(brick_tables, cy)), h1 = as_uintL(tz_gather_uint(brick_tables, cy + 1));
                    i0 = as_uintL(tz_gather_uint(brick_tables, cz)), i1 = as_uintL(tz_gather_uint(brick_tables, cz + 1));
                }
                const uintL address[8] = {g0 + h0 + i0, g1 + h0 + i0, g0 + h1 + i0, g0 + h0 + i1,
                                          g1 + h0 + i1, g0 + h1 + i1, g1 + h1 + i0, g1 + h1 + i1};
                const intL entered = select((intL)0, index, from_grid);
                const intL flags = tz_gather_uint(homogeneous_flags, entered >> 5);
                homogeneous = select(homogeneous, use_homogeneous ? -((flags >> (entered & 31)) & 1) : (intL)0,
                                     from_grid);
                const uintL lane_base = select((uintL)0u, (uintL)voxel_offset, from_grid);
                if (interleaved) {
                    #pragma unroll
                    for (int n = 0; n < 8; ++n)
                        tz_read_vertexL(voxels, lane_base + address[n] * (uintL)voxel_stride, from_grid, n, values);
                } else {
                    for (int n = 0; n < 8; ++n)
                        for (int l = 0; l < TZ_CHANNELS; ++l) {
                            const uintL i = lane_base + address[n] * (uintL)voxel_stride + (uint)l * (uintL)channel_stride;
#define TZ_VOXEL_AT(j) voxels[i.s##j]
                            const floatL fetched = (floatL)(TZ_EACH_LANE(TZ_VOXEL_AT));
                            values[l][n] = select(values[l][n], fetched, from_grid);
                        }
                }
            }
#if TZ_BRICK_CACHE
            const intL from_slot = entering & resident;
            if (tz_any(from_slot)) {
                /* raycast.cl's read of a resident cell: its eight vertices in the brick's slot, all
                 * channels; homogeneous where they agree in every channel (the flags' definition),
                 * so that a frame with every brick resident is the uncapped frame bit for bit. */
                const int C = TZ_CHANNELS, dx = C, dy = A * C, dz = A * A * C;
                const int offsets[8] = {0, dx, dy, dz, dx + dz, dy + dz, dx + dy, dx + dy + dz};
                const intL in_brick =
                    (((cell0[2] - brick_z * E) * A + cell0[1] - brick_y * E) * A + cell0[0] - brick_x * E) * C;
                /* Unsigned: the slots may hold more than 2^31 samples (their offsets are 32-bit). */
                const uintL slot_base =
                    select((uintL)0u, as_uintL(brick_slot) * (uint)cache->slot_samples + as_uintL(in_brick), from_slot);
                #pragma unroll
                for (int n = 0; n < 8; ++n) tz_read_vertexL(cache_voxels, slot_base + (uint)offsets[n], from_slot, n, values);
                intL equal = -1;
                for (int l = 0; l < TZ_CHANNELS; ++l)
                    for (int n = 1; n < 8; ++n) equal &= values[l][n] == values[l][0];
                homogeneous = select(homogeneous, use_homogeneous ? equal : (intL)0, from_slot);
            }
#endif
        }

        floatL weights[8]; /* tz_trilinear_weights, shared by all channels */
        {
            const floatL x = frac[0], y = frac[1], z = frac[2];
            const floatL ix = 1.0f - x, iy = 1.0f - y, iz = 1.0f - z;
            const floatL ixiy = ix * iy, xiy = x * iy, ixy = ix * y, xy = x * y;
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
        floatL gradient_scale[3];
        for (int a = 0; a < 3; ++a) {
            gradient_scale[a] = inv_spacing[a];
#if TZ_BRICK_CACHE
            gradient_scale[a] = select(gradient_scale[a], (floatL)inv_spacing0[a], resident);
#endif
        }
        const int any_homogeneous = tz_any(homogeneous & sampling);
        const int any_general = tz_any(~homogeneous & sampling);

        floatL alpha[TZ_CHANNELS], rgb[3 * TZ_CHANNELS];
        #pragma unroll
        for (int l = 0; l < TZ_CHANNELS; ++l) {
            intL on = ((active >> l) & 1) != 0;
            alpha[l] = 0.0f;
            rgb[3 * l] = rgb[3 * l + 1] = rgb[3 * l + 2] = 0.0f;
            constant const TzChannelParams* ch = &params->channels[l];
            const float low = ch->window_low, high = ch->window_high;
            const floatL* v = values[l];
            if (modes[l] == TZ_MODE_ISO) {
                on &= tau[l] != 0.0f; /* not yet at its surface */
                const intL crossing = on & (tz_interpolateL(v, weights) >= ch->iso_value);
                if (!tz_any(crossing)) continue;
                int crossing_l[TZ_LANES], start_l_k[TZ_LANES];
                float t_l[TZ_LANES];
                vstoreL(crossing, 0, crossing_l);
#if TZ_LOD
                vstoreL(K_lanes[0], 0, start_l_k);
#else
                vstoreL(k_first, 0, start_l_k);
#endif
                vstoreL(t, 0, t_l);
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
                tau[l] = select(tau[l], (floatL)0.0f, crossing);
                continue;
            }
            if (modes[l] == TZ_MODE_MIP) {
                on &= mip_max[l] < 1.0f;
                if (skip_empty && tz_any(on)) {
                    /* A cell whose vertices all lie at or below the running maximum cannot
                     * raise it (trilinear values stay within their vertices'). */
                    floatL top = v[0];
                    for (int n = 1; n < 8; ++n) top = fmax(top, v[n]);
                    on &= tz_windowL(top, low, high) > mip_max[l];
                }
            }
            if (!tz_any(on)) continue;
            global const float* table = tables + ch->lut_offset;

            /* Classification, as raycast.cl: homogeneous cells from one vertex, the rest by
             * the scene's classification order. */
            floatL step_alpha = 0.0f, u = 0.0f;
            if (any_general) {
                if (params->classification == TZ_PRE_CLASSIFICATION) {
                    floatL a8[8];
                    for (int n = 0; n < 8; ++n) a8[n] = tz_lookupL(table, ch->lut_size, tz_windowL(v[n], low, high));
                    step_alpha = tz_interpolateL(a8, weights);
                    if (ch->color_ramp) u = tz_windowL(tz_interpolateL(v, weights), low, high);
                } else {
                    u = tz_windowL(tz_interpolateL(v, weights), low, high);
                    step_alpha = tz_lookupL(table, ch->lut_size, u);
                }
            }
            if (any_homogeneous) {
                const floatL u_flat = tz_windowL(v[0], low, high);
                u = select(u, u_flat, homogeneous);
                step_alpha = select(step_alpha, tz_lookupL(table, ch->lut_size, u_flat), homogeneous);
            }
            step_alpha = select((floatL)0.0f, step_alpha, on);
            if (top_shift > 0) {
                /* tz_lod_alpha, lane by lane: the same squarings. */
                floatL transmit = 1.0f - step_alpha;
                for (int i = 0; i < top_shift; ++i) transmit = select(transmit, transmit * transmit, (intL)i < (intL)shift);
                step_alpha = select(step_alpha, 1.0f - transmit, (intL)shift > 0);
            }
            const intL visible = step_alpha > 0.0f;
            if (modes[l] == TZ_MODE_MIP) {
                /* The opacity table gates which samples count. */
                mip_max[l] = select(mip_max[l], fmax(mip_max[l], u), visible);
                continue;
            }
            if (!tz_any(visible)) continue;

            /* tz_phong, lane by lane; a homogeneous cell has no gradient, hence no normal. */
            floatL factor = 1.0f, spec = 0.0f;
            if (params->shading && modes[l] == TZ_MODE_COMPOSITE) { /* additive: unshaded */
                floatL grad[3];
                tz_gradientL(v, frac[0], frac[1], frac[2], grad);
                for (int a = 0; a < 3; ++a) grad[a] = select(grad[a] * gradient_scale[a], (floatL)0.0f, homogeneous);
                const floatL len2 = grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2];
                const intL has_normal = len2 > 1e-20f;
                const floatL inv_len = 1.0f / sqrt(select((floatL)1.0f, len2, has_normal));
                const floatL cos_theta =
                    fmin(fabs((grad[0] * dir[0] + grad[1] * dir[1] + grad[2] * dir[2]) * inv_len), 1.0f);
                factor = select((floatL)(params->ambient + params->diffuse), params->ambient + params->diffuse * cos_theta,
                                has_normal);
                /* Lanes below the floor (tz_phong) take 0, and their power is taken of 0: a
                 * subnormal in any lane would cost the whole instruction an assist. */
                const intL highlight = has_normal & (cos_theta >= params->specular_floor);
                const floatL power = tz_pow_intL(select((floatL)0.0f, cos_theta, highlight), params->shininess);
                spec = select((floatL)0.0f, params->specular * power, highlight);
            }
            floatL color[3] = {ch->color[0], ch->color[1], ch->color[2]};
            if (ch->color_ramp) {
                /* tz_lookup_color */
                global const float* ramp = color_tables + 3 * ch->lut_offset;
                const floatL f = u * (float)(ch->lut_size - 1);
                const intL i = clamp(convert_intL(f), 0, ch->lut_size - 2);
                const floatL w = f - convert_floatL(i);
                for (int c = 0; c < 3; ++c)
                    color[c] = tz_gather_float(ramp, 3 * i + c) * (1.0f - w) + tz_gather_float(ramp, 3 * (i + 1) + c) * w;
            }
            for (int c = 0; c < 3; ++c) rgb[3 * l + c] = color[c] * factor + spec;
            if (modes[l] == TZ_MODE_ADDITIVE) {
                for (int c = 0; c < 3; ++c) composite[3 * l + c] += select((floatL)0.0f, rgb[3 * l + c] * step_alpha, visible);
                continue;
            }
            alpha[l] = step_alpha;
        }

        /* tz_composite_sample, lane by lane. */
        floatL alpha_sum = 0.0f;
        for (int l = 0; l < TZ_CHANNELS; ++l) alpha_sum += alpha[l];
        if (tz_any(alpha_sum > 0.0f)) {
            const floatL inv_sum = 1.0f / alpha_sum;
            #pragma unroll
            for (int l = 0; l < TZ_CHANNELS; ++l) {
                const intL adds = alpha[l] > 0.0f;
                const floatL weight = alpha[l] * tau[l];
                const floatL percentage = alpha[l] * inv_sum;
                for (int c = 0; c < 3; ++c) {
                    const floatL contribution = rgb[3 * l + c] * weight;
                    composite[3 * l + c] = select(composite[3 * l + c], composite[3 * l + c] + contribution, adds);
                    combined[c] = select(combined[c], combined[c] + contribution * percentage, adds);
                }
                tau[l] = select(tau[l], tau[l] * (1.0f - alpha[l]), adds);
            }
        }
        /* tz_channel_done for every channel, lane by lane: a lane stops when all are. */
        intL done = -1;
        #pragma unroll
        for (int l = 0; l < TZ_CHANNELS; ++l) {
            if (modes[l] == TZ_MODE_COMPOSITE) done &= termination > 0.0f ? tau[l] < termination : (intL)0;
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
        /* Composite channels alone: tz_ray_coverage and tz_composite_background for all the
         * lanes at once, then the stores (lane by lane, this tail took 11 % of a coloc frame). */
        floatL coverage = 0.0f, min_tau = 1.0f;
        for (int l = 0; l < TZ_CHANNELS; ++l) {
            coverage = fmax(coverage, 1.0f - tau[l]);
            min_tau = fmin(min_tau, tau[l]);
            for (int c = 0; c < 3; ++c) composite[3 * l + c] += background[c] * tau[l];
        }
        for (int c = 0; c < 3; ++c) combined[c] += background[c] * min_tau;
        for (int l = 0; l < TZ_CHANNELS; ++l)
            tz_store_rgbL(channel_images + 3 * l * plane, out, composite[3 * l], composite[3 * l + 1], composite[3 * l + 2]);
        tz_store_rgbL(combined_image, out, combined[0], combined[1], combined[2]);
        if (pixel_count > 0) {
            float coverage_l[TZ_LANES];
            vstoreL(coverage, 0, coverage_l);
            for (int j = 0; j < TZ_LANES; ++j)
                if (out[j] >= 0) opacity_image[out[j]] = coverage_l[j];
        }
        return;
    }
    /* The other modes: tz_combine_modes, tz_ray_coverage and tz_composite_background lane by lane. */
    float tau_l[TZ_CHANNELS][TZ_LANES], composite_l[3 * TZ_CHANNELS][TZ_LANES], combined_l[3][TZ_LANES];
    float mip_l[TZ_CHANNELS][TZ_LANES];
    for (int l = 0; l < TZ_CHANNELS; ++l) {
        vstoreL(tau[l], 0, tau_l[l]);
        vstoreL(mip_max[l], 0, mip_l[l]);
        for (int c = 0; c < 3; ++c) vstoreL(composite[3 * l + c], 0, composite_l[3 * l + c]);
    }
    for (int c = 0; c < 3; ++c) vstoreL(combined[c], 0, combined_l[c]);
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
