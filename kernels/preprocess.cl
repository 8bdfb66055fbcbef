/* preprocess.cl — the pre-processing steps of one channel (METHOD §3), on uint16 buffers.
 *
 * They compute what host/preprocess.cpp's reference computes, value for value; the exact
 * definitions are in docs/preprocessing.md. Everything is integer arithmetic, so the two
 * implementations agree bit for bit by construction, not by tolerance. 8-bit channels travel
 * as ushort too (values 0..255), which keeps one set of kernels for both sample types.
 *
 * Percentiles and the equalisation table come from the channel's histogram, which
 * tz_histogram counts here and the host turns into stretch bounds or a lookup table with the
 * same functions the reference uses.
 *
 * Compile-time parameters (defaults make the file compile on its own):
 *   TZ_MEDIAN_CAPACITY  the largest median window, in voxels: 343 = 7×7×7, which also holds
 *                       the largest 2-D window 15×15 = 225. The host never asks for more.
 */

#ifndef TZ_MEDIAN_CAPACITY
#define TZ_MEDIAN_CAPACITY 343
#endif

/* The element of rank `rank` (0-based) of a[0..n): Wirth's selection (Hoare partitioning,
 * narrowing to the side that holds the rank). It reorders `a`, needs no extra memory, and its
 * strict comparisons stop on equal values, so windows full of one value (dark background)
 * partition evenly instead of degrading to quadratic time. The element of a given rank is
 * unique, so any correct selection gives the reference's std::nth_element result. */
ushort tz_select(ushort* a, int n, int rank) {
    int lo = 0, hi = n - 1;
    while (lo < hi) {
        const ushort pivot = a[rank];
        int i = lo, j = hi;
        do {
            while (a[i] < pivot) ++i;
            while (pivot < a[j]) --j;
            if (i <= j) {
                const ushort t = a[i];
                a[i] = a[j];
                a[j] = t;
                ++i;
                --j;
            }
        } while (i <= j);
        if (j < rank) lo = i;
        if (rank < i) hi = j;
    }
    return a[rank];
}

/* Median of the (2·radius+1)² (radius_z = 0: slice by slice) or (2·radius+1)³ window centred
 * on the voxel, coordinates clamped to the volume (the edge voxels are replicated). One
 * work-item per voxel, global size exactly (nx, ny, nz). `in` and `out` must differ. */
kernel void tz_median(global const ushort* in, global ushort* out, const int nx, const int ny,
                      const int nz, const int radius, const int radius_z) {
    const int x = (int)get_global_id(0);
    const int y = (int)get_global_id(1);
    const int z = (int)get_global_id(2);
    if (x >= nx || y >= ny || z >= nz) return;

    ushort window[TZ_MEDIAN_CAPACITY];
    int n = 0;
    for (int dz = -radius_z; dz <= radius_z; ++dz) {
        const int zz = clamp(z + dz, 0, nz - 1);
        for (int dy = -radius; dy <= radius; ++dy) {
            const int yy = clamp(y + dy, 0, ny - 1);
            global const ushort* row = in + ((size_t)zz * (size_t)ny + (size_t)yy) * (size_t)nx;
            for (int dx = -radius; dx <= radius; ++dx) window[n++] = row[clamp(x + dx, 0, nx - 1)];
        }
    }
    out[((size_t)z * (size_t)ny + (size_t)y) * (size_t)nx + (size_t)x] = tz_select(window, n, n / 2);
}

/* One count per voxel into bins[value]; the host zeroes the bins first. Integer atomics make
 * the counts exact whatever the order of the work-items. */
kernel void tz_histogram(global const ushort* data, global uint* bins, const uint count) {
    const uint i = (uint)get_global_id(0);
    if (i >= count) return;
    atomic_inc(&bins[data[i]]);
}

/* Contrast stretching, in place: [lo, hi] onto [0, max_value], rounding half up, clamping.
 * In 64-bit integers because (v − lo)·max·2 reaches 2^33 for 16-bit data. The host only
 * calls it with lo < hi. */
kernel void tz_stretch(global ushort* data, const uint count, const uint lo, const uint hi,
                       const uint max_value) {
    const uint i = (uint)get_global_id(0);
    if (i >= count) return;
    const uint v = data[i];
    if (v <= lo) {
        data[i] = 0;
    } else if (v >= hi) {
        data[i] = (ushort)max_value;
    } else {
        const ulong range = (ulong)(hi - lo);
        data[i] = (ushort)(((ulong)(v - lo) * (ulong)max_value * 2ul + range) / (2ul * range));
    }
}

/* Histogram equalisation (and any other value mapping), in place: v -> table[v]. */
kernel void tz_apply_table(global ushort* data, const uint count, global const ushort* table) {
    const uint i = (uint)get_global_id(0);
    if (i >= count) return;
    data[i] = table[data[i]];
}

/* Thresholding, in place: values below `level` become 0, the others stay. */
kernel void tz_threshold(global ushort* data, const uint count, const uint level) {
    const uint i = (uint)get_global_id(0);
    if (i >= count) return;
    if ((uint)data[i] < level) data[i] = 0;
}
