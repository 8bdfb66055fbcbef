#include "host/viewer/render_worker.h"

#include "host/error.h"

namespace tinviz {

std::exception_ptr RenderWorker::workerStopped() {
    return std::make_exception_ptr(Error("the viewer is shutting down"));
}

RenderWorker::RenderWorker() : thread_([this] { loop(); }) {}

RenderWorker::~RenderWorker() {
    stop();
    if (thread_.joinable()) thread_.join();
}

void RenderWorker::stop() {
    std::deque<Task> left;
    {
        std::lock_guard lock(mutex_);
        stopping_ = true;
        left.swap(tasks_);
        for (Task& task : background_) left.push_back(std::move(task));
        background_.clear();
    }
    wake_.notify_all();
    for (Task& task : left) task.drop();
}

void RenderWorker::enqueue(std::function<void()> run, std::function<void()> drop, TaskPriority priority) {
    {
        std::lock_guard lock(mutex_);
        if (!stopping_) {
            (priority == TaskPriority::Interactive ? tasks_ : background_).push_back({std::move(run), std::move(drop)});
            wake_.notify_one();
            return;
        }
    }
    drop();
}

void RenderWorker::loop() {
    for (;;) {
        Task task;
        {
            std::unique_lock lock(mutex_);
            wake_.wait(lock, [this] { return stopping_ || !tasks_.empty() || !background_.empty(); });
            std::deque<Task>& queue = !tasks_.empty() ? tasks_ : background_;
            if (queue.empty()) return;  // stopping, nothing left
            task = std::move(queue.front());
            queue.pop_front();
        }
        task.run();  // exceptions go to the task's future
    }
}

}  // namespace tinviz
