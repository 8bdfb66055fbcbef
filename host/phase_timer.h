#pragma once
// Wall-clock and process CPU time of one phase of the set-up, for the debug log. On a shared
// machine the wall time of a phase says more about the other processes than about the phase;
// the CPU time (all of the process's threads) does not, and with the wall time it shows how
// parallel the phase ran.
#include <chrono>
#include <ctime>

namespace tinviz {

class PhaseTimer {
public:
    PhaseTimer() : wall_(std::chrono::steady_clock::now()), cpu_(processCpuSeconds()) {}
    double wallMs() const {
        return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - wall_).count();
    }
    double cpuMs() const { return (processCpuSeconds() - cpu_) * 1e3; }

private:
    static double processCpuSeconds() {
        timespec t{};
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
        return double(t.tv_sec) + double(t.tv_nsec) * 1e-9;
    }
    std::chrono::steady_clock::time_point wall_;
    double cpu_;
};

}  // namespace tinviz
