#include "host/io/readers/parallel_planes.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <future>
#include <thread>

namespace tinviz::readers {

std::size_t decodeThreads() { return std::clamp<std::size_t>(std::thread::hardware_concurrency(), 1, 8); }

LoadProgress passProgress(const LoadProgress& progress, std::size_t pass, std::size_t passes) {
    if (!progress) return {};
    return [progress, pass, passes](const LoadStatus& status) {
        progress({status.path, pass * status.planes_total + status.planes_done, passes * status.planes_total});
    };
}

void decodePlanes(const std::vector<std::size_t>& order, const PlaneDecoderFactory& make_decoder,
                  const std::string& path, const LoadProgress& progress) {
    const std::size_t count = order.size();
    const std::size_t threads = std::min(decodeThreads(), count);
    if (threads <= 1) {
        const PlaneDecoder decode = make_decoder();
        for (std::size_t i = 0; i < count; ++i) {
            decode(order[i]);
            if (progress) progress({path, i + 1, count});
        }
        return;
    }
    // Each run stops at its first failure and records where in `order` it happened; the
    // earliest is the one a serial pass would have met (every plane before it succeeded).
    std::atomic<std::size_t> done{0};
    std::vector<std::size_t> failed_at(threads, count);
    std::vector<std::exception_ptr> failure(threads);
    std::vector<std::future<void>> runs;
    for (std::size_t t = 0; t < threads; ++t) {
        const std::size_t begin = count * t / threads, end = count * (t + 1) / threads;
        runs.push_back(std::async(std::launch::async, [&, t, begin, end] {
            std::size_t i = begin;
            try {
                const PlaneDecoder decode = make_decoder();
                for (; i < end; ++i) {
                    decode(order[i]);
                    done.fetch_add(1, std::memory_order_relaxed);
                }
            } catch (...) {
                failed_at[t] = i;
                failure[t] = std::current_exception();
            }
        }));
    }
    for (auto& run : runs) {
        while (run.wait_for(std::chrono::milliseconds(100)) != std::future_status::ready)
            if (progress) progress({path, done.load(std::memory_order_relaxed), count});
    }
    const auto first = std::min_element(failed_at.begin(), failed_at.end());
    if (*first != count) std::rethrow_exception(failure[std::size_t(first - failed_at.begin())]);
    if (progress) progress({path, count, count});
}

}  // namespace tinviz::readers
