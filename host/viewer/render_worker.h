#pragma once
// The one thread that owns the renderer. HTTP threads never call OpenCL: they hand tasks to
// this worker, which runs them one at a time and in arrival order within a priority, and
// wait for the answer. Background tasks (the overview) run only when no interactive task
// (scene changes, frames, queries) waits, so the view the user is steering never queues
// behind a secondary one.
#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <mutex>
#include <thread>
#include <type_traits>

namespace tinviz {

enum class TaskPriority { Interactive, Background };

class RenderWorker {
public:
    RenderWorker();
    ~RenderWorker();  // finishes the task in flight; tasks still queued fail with an Error
    RenderWorker(const RenderWorker&) = delete;
    RenderWorker& operator=(const RenderWorker&) = delete;

    // Queues `task` and returns its future; the task's exception, if any, reaches the future.
    template <class F>
    auto post(F task, TaskPriority priority = TaskPriority::Interactive) -> std::future<std::invoke_result_t<F>> {
        using R = std::invoke_result_t<F>;
        auto promise = std::make_shared<std::promise<R>>();
        auto body = std::make_shared<F>(std::move(task));
        std::future<R> result = promise->get_future();
        auto run = [promise, body] {
            try {
                if constexpr (std::is_void_v<R>) {
                    (*body)();
                    promise->set_value();
                } else {
                    promise->set_value((*body)());
                }
            } catch (...) {
                promise->set_exception(std::current_exception());
            }
        };
        // A task that never runs still answers: its waiter gets an error instead of hanging.
        auto drop = [promise] { promise->set_exception(workerStopped()); };
        enqueue(std::move(run), std::move(drop), priority);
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
    static std::exception_ptr workerStopped();
    void enqueue(std::function<void()> run, std::function<void()> drop, TaskPriority priority);
    void loop();

    std::mutex mutex_;
    std::condition_variable wake_;
    std::deque<Task> tasks_;       // interactive
    std::deque<Task> background_;  // run when tasks_ is empty
    bool stopping_ = false;
    std::thread thread_;
};

}  // namespace tinviz
