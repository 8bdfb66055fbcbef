#pragma once
// Which cells a channel's classification may show, decided from a cell's vertex range alone:
// the occupancy test behind empty-space skipping (occupiedCells, host/accel/acceleration.h).
#include <algorithm>
#include <cstdint>
#include <vector>

#include "host/scene/scene.h"

namespace tinviz {

// For every data value v of one channel, how many non-zero table entries lie before the first
// entry a sample near v may read (below[v]) and up to the last one (through[v]): a cell with
// vertex range [vmin, vmax] can classify non-zero iff
//   max(through[vmin], through[vmax]) − min(below[vmin], below[vmax]) > 0,
// an O(1) test (the min/max make it hold for inverted windows too, where the smaller value maps
// to the larger u).
//
// tz_lookup reads entries i and i+1 with i = floor(f), f = u·(n−1), so in exact arithmetic the
// reachable entries are floor(f(vmin)) .. floor(f(vmax)) + 1. The casters evaluate E3 and the
// window in float, though: a sample in a cell whose vertices are all V may come out a few ulps
// away from V, and a value whose f is an exact integer in real arithmetic may land just below
// it (reading the entry before with a tiny weight). Widening by bounds on those rounding errors
// keeps the test conservative; the margins are far below one entry.
class ReachableEntries {
public:
    // `table` holds ch.lut_size entries; values run from 0 to max_value.
    ReachableEntries(const TzChannelParams& ch, const float* table, std::uint16_t max_value);

    bool any() const { return any_; }
    bool reachesNonZero(std::uint16_t vmin, std::uint16_t vmax) const {
        const Entries a = entries_[vmin], b = entries_[vmax];
        return std::max(a.through, b.through) - std::min(a.below, b.below) > 0;
    }

    // Where the test above is two comparisons: for vmin ≤ vmax it is then
    // vmax ≥ from() && vmin ≤ through() (see findThresholds).
    bool hasThresholds() const { return thresholds_; }
    std::uint16_t from() const { return from_; }
    std::uint16_t through() const { return through_; }

private:
    // Transfer functions are mostly one run of non-zero entries (a ramp, a Bezier bump) under a
    // window that rises with the value. Then the hull of two values' entry ranges meets the run
    // iff the upper end of one range reaches the run's start (through[v] > 0) and the lower end
    // of one lies before its end (below[v] < total). Where each of those holds exactly from some
    // value on, and up to some value, the test is vmax ≥ from_ and vmin ≤ through_: comparisons
    // of the cell rows' minima and maxima, which the compiler vectorises, in place of two table
    // reads per cell and channel.
    void findThresholds(const float* table, int n, int total);

    // below and through of one value side by side: one cache line read per value, not two.
    struct Entries {
        int below, through;
    };
    bool any_ = false;
    std::vector<Entries> entries_;
    bool thresholds_ = false;
    std::uint16_t from_ = 0, through_ = 0;
};

}  // namespace tinviz
