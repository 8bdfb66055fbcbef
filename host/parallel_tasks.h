#pragma once
// A parallel loop for the set-up's passes over the volume (bricking, cell classification, the
// distance field, statistics): independent tasks on a few threads.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace tinviz {

// How many threads parallelTasks uses for `tasks` tasks: the hardware's, at most 8.
inline std::size_t workerCount(std::size_t tasks) {
    return std::max<std::size_t>(1, std::min<std::size_t>(tasks, std::clamp(std::thread::hardware_concurrency(), 1u, 8u)));
}

// Runs fn(task, worker) for task = 0 .. tasks−1 on workerCount(tasks) threads, each taking the
// next task in turn; worker (0 .. workerCount − 1) names the thread, for its own scratch. The
// first exception, if any, is rethrown here.
template <class Fn>
void parallelTasks(std::size_t tasks, Fn&& fn) {
    const std::size_t threads = workerCount(tasks);
    std::atomic<std::size_t> next{0};
    std::exception_ptr failure;
    std::mutex failure_mutex;
    const auto work = [&](std::size_t worker) {
        try {
            for (std::size_t t = next++; t < tasks; t = next++) fn(t, worker);
        } catch (...) {
            const std::lock_guard<std::mutex> lock(failure_mutex);
            if (!failure) failure = std::current_exception();
            next = tasks;
        }
    };
    std::vector<std::thread> workers;
    for (std::size_t t = 1; t < threads; ++t) workers.emplace_back(work, t);
    work(0);
    for (auto& w : workers) w.join();
    if (failure) std::rethrow_exception(failure);
}

}  // namespace tinviz
