// The occupancy test of a channel's classification (host/accel/reachable_entries.h).
#include "host/accel/reachable_entries.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

namespace tinviz {

ReachableEntries::ReachableEntries(const TzChannelParams& ch, const float* table, std::uint16_t max_value) {
    const int n = ch.lut_size;
    std::vector<int> nonzero(std::size_t(n) + 1, 0);  // non-zero entries among 0 .. e−1
    for (int e = 0; e < n; ++e) nonzero[e + 1] = nonzero[e] + (table[e] != 0.0f ? 1 : 0);
    any_ = nonzero.back() > 0;

    // E3 in float: 8 products of 3 factors and 7 sums, each rounding by at most 2^−24
    // relative to the largest vertex value; 64·FLT_EPSILON is several times that bound
    // (and leaves room for a GPU's contracted multiply-adds).
    const double dv = 64.0 * FLT_EPSILON * double(max_value);
    // The window's subtraction and division and the scaling by n−1 move u by a few ulps.
    const double du = 16.0 * FLT_EPSILON;
    const double low = ch.window_low, high = ch.window_high;
    const auto window = [&](double v) {
        // tz_window: a zero-width window divides by zero; values above it read 1, the rest
        // 0 (NaN clamps to 0 through fmax).
        if (high == low) return v > low ? 1.0 : 0.0;
        return std::clamp((v - low) / (high - low), 0.0, 1.0);
    };
    const double scale = double(n - 1);
    entries_.resize(std::size_t(max_value) + 1);
    for (std::size_t v = 0; v < entries_.size(); ++v) {
        const double ua = window(double(v) - dv), ub = window(double(v) + dv);
        const double f0 = std::max((std::min(ua, ub) - du) * scale, 0.0);
        const double f1 = (std::max(ua, ub) + du) * scale;
        const int first = std::min(int(std::floor(f0)), n - 1);
        const int last = std::min(int(std::floor(f1)) + 1, n - 1);
        entries_[v] = {nonzero[first], nonzero[last + 1]};
    }
    findThresholds(table, n, nonzero.back());
}

void ReachableEntries::findThresholds(const float* table, int n, int total) {
    int first = 0, last = n - 1;
    while (first < n && table[first] == 0.0f) ++first;
    while (last >= 0 && table[last] == 0.0f) --last;
    if (total == 0 || last - first + 1 != total) return;  // no run, or more than one
    const int count = int(entries_.size());
    int from = count, through = -1;  // the first value with through > 0, the last with below < total
    for (int v = 0; v < count; ++v) {
        if (from == count && entries_[std::size_t(v)].through > 0) from = v;
        if (entries_[std::size_t(v)].below < total) through = v;
    }
    if (from == count || through < 0) return;  // no value reaches the run: the general test says so
    // Each condition must hold on one side of its value and fail on the other (an inverted
    // window turns them round; the general test stays for it).
    for (int v = 0; v < count; ++v) {
        const Entries e = entries_[std::size_t(v)];
        if ((e.through > 0) != (v >= from) || (e.below < total) != (v <= through)) return;
    }
    from_ = std::uint16_t(from);
    through_ = std::uint16_t(through);
    thresholds_ = true;
}

}  // namespace tinviz
