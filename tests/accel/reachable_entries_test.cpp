// The occupancy test's two forms: where ReachableEntries offers thresholds, they must decide
// every vertex range exactly as its table test does.
#include "host/accel/reachable_entries.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace tinviz {
namespace {

struct Case {
    std::string what;
    float low, high;
    std::vector<float> table;
    int max_value;
    bool thresholds;  // whether the fast form is expected
};

std::vector<float> table(int n, const std::vector<std::pair<int, int>>& runs) {
    std::vector<float> t(std::size_t(n), 0.0f);
    for (auto [a, b] : runs)
        for (int e = a; e <= b; ++e) t[std::size_t(e)] = 0.25f + 0.5f * float(e - a) / float(b - a + 1);
    return t;
}

// Every range [vmin, vmax] of values 0..max (16-bit cases: every value against a spread of others).
void checkEveryRange(const Case& c) {
    TzChannelParams ch{};
    ch.window_low = c.low;
    ch.window_high = c.high;
    ch.lut_size = int(c.table.size());
    const ReachableEntries reach(ch, c.table.data(), std::uint16_t(c.max_value));
    ASSERT_EQ(reach.hasThresholds(), c.thresholds) << c.what;
    if (!reach.hasThresholds()) return;
    const int stride = c.max_value > 1023 ? 97 : 1;
    int reached = 0, missed = 0;
    for (int vmin = 0; vmin <= c.max_value; ++vmin)
        for (int vmax = vmin; vmax <= c.max_value; vmax += (vmax == vmin ? 1 : stride)) {
            const bool table_test = reach.reachesNonZero(std::uint16_t(vmin), std::uint16_t(vmax));
            const bool fast = vmax >= reach.from() && vmin <= reach.through();
            ASSERT_EQ(fast, table_test) << c.what << ": range " << vmin << ".." << vmax << " (from " << reach.from()
                                        << ", through " << reach.through() << ")";
            (table_test ? reached : missed)++;
        }
    // Both answers occur: the thresholds lie inside the value range.
    EXPECT_GT(reached, 0) << c.what;
    EXPECT_GT(missed, 0) << c.what;
}

TEST(ReachableEntries, ThresholdsDecideEveryRangeAsTheTableDoes) {
    const std::vector<Case> cases = {
        {"ramp from entry 90", 0.5f, 255.5f, table(256, {{91, 255}}), 255, true},
        {"bump 40..120", 0.5f, 255.5f, table(256, {{40, 120}}), 255, true},
        {"one entry", 0.5f, 255.5f, table(256, {{77, 77}}), 255, true},
        {"off-grid window", 37.3f, 201.9f, table(256, {{120, 200}}), 255, true},
        {"narrow window of a 12-bit range", 1000.0f, 1100.0f, table(256, {{30, 60}}), 4095, true},
        {"16-bit, 4096 entries", 7.5f, 7.5f + 16.0f * 4095.0f, table(4096, {{2500, 3900}}), 65535, true},
        {"window wider than the values", -300.0f, 900.0f, table(256, {{100, 140}}), 255, true},
    };
    for (const Case& c : cases) checkEveryRange(c);
}

TEST(ReachableEntries, TablesWithoutTheThresholdFormKeepTheTableTest) {
    // Two runs (a cell between them may reach neither), an inverted window (the conditions turn
    // round), nothing non-zero, and a run no value reaches.
    const std::vector<Case> cases = {
        {"two runs", 0.5f, 255.5f, table(256, {{40, 60}, {150, 170}}), 255, false},
        {"inverted window", 255.5f, 0.5f, table(256, {{40, 120}}), 255, false},
        {"all zero", 0.5f, 255.5f, table(256, {}), 255, false},
        {"a run above every value", 0.5f, 1000.5f, table(256, {{200, 255}}), 255, false},
    };
    for (const Case& c : cases) checkEveryRange(c);
}

}  // namespace
}  // namespace tinviz
