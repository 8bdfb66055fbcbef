#include "host/viewer/render_worker.h"

#include "host/error.h"

namespace tinviz {

void throwWorkerStopped() { throw Error("the viewer is shutting down"); }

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
    }
    wake_.notify_all();
    for (Task& task : left) task.drop();
}

void RenderWorker::enqueue(std::function<void()> run, std::function<void()> drop) {
    {
        std::lock_guard lock(mutex_);
        if (!stopping_) {
            tasks_.push_back({std::move(run), std::move(drop)});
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
            wake_.wait(lock, [this] { return stopping_ || !tasks_.empty(); });
            if (tasks_.empty()) return;  // stopping, nothing left
            task = std::move(tasks_.front());
            tasks_.pop_front();
        }
        task.run();  // a packaged_task: exceptions go to its future
    }
}

}  // namespace tinviz
