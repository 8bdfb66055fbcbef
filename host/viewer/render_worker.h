#pragma once
// The one thread that owns the renderer. HTTP threads never call OpenCL: they hand tasks to
// this worker, which runs them one at a time in arrival order, and wait for the answer.
#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <mutex>
#include <thread>
#include <type_traits>

namespace tinviz {

class RenderWorker {
public:
    RenderWorker();
    ~RenderWorker();  // finishes the task in flight; tasks still queued fail with an Error
    RenderWorker(const RenderWorker&) = delete;
    RenderWorker& operator=(const RenderWorker&) = delete;

    // Queues `task` and returns its future; the task's exception, if any, reaches the future.
    template <class F>
    auto post(F task) -> std::future<std::invoke_result_t<F>> {
        using R = std::invoke_result_t<F>;
        auto job = std::make_shared<std::packaged_task<R()>>(std::move(task));
        std::future<R> result = job->get_future();
        enqueue([job] { (*job)(); }, [job] { dropped(*job); });
        return result;
    }

    // post(task).get(): runs `task` on the worker and waits for it.
    template <class F>
    auto call(F task) -> std::invoke_result_t<F> {
        return post(std::move(task)).get();
    }

    void stop();  // idempotent; later posts fail with an Error

private:
    struct Task {
        std::function<void()> run;
        std::function<void()> drop;  // when the worker stops before running it
    };
    template <class R>
    static void dropped(std::packaged_task<R()>& job);
    void enqueue(std::function<void()> run, std::function<void()> drop);
    void loop();

    std::mutex mutex_;
    std::condition_variable wake_;
    std::deque<Task> tasks_;
    bool stopping_ = false;
    std::thread thread_;
};

// A task that never ran still answers: its waiter gets an error instead of hanging.
void throwWorkerStopped();

template <class R>
void RenderWorker::dropped(std::packaged_task<R()>& job) {
    // Replace the job's body by one that throws, and run it, so the future holds the error.
    std::packaged_task<R()> failing([]() -> R { throwWorkerStopped(); std::terminate(); });
    std::swap(job, failing);
    job();
}

}  // namespace tinviz
