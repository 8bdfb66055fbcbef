#include "host/session/load_progress.h"

#include <unistd.h>

#include <fmt/format.h>

#include <filesystem>
#include <memory>

namespace tinviz {

LoadProgressLine::LoadProgressLine(std::FILE* out, bool terminal, std::chrono::milliseconds quiet_for)
    : out_(out), terminal_(terminal), quiet_for_(quiet_for) {}

void LoadProgressLine::operator()(const LoadStatus& status) {
    const auto now = std::chrono::steady_clock::now();
    if (status.path != path_) {  // a new input: its own line, its own second of quiet
        path_ = status.path;
        started_ = now;
        quarter_told_ = -1;
        ended_ = false;
    }
    if (ended_ || status.planes_total == 0 || now - started_ < quiet_for_) return;
    const bool done = status.planes_done >= status.planes_total;
    const int percent = int(100 * status.planes_done / status.planes_total);
    const int quarter = percent / 25;
    if (!terminal_ && quarter <= quarter_told_) return;
    const std::string line =
        fmt::format("loading {}: {} % ({} of {} planes)", std::filesystem::path(status.path).filename().string(),
                    percent, status.planes_done, status.planes_total);
    if (terminal_)
        fmt::print(out_, "\r{}{}", line, done ? "\n" : "");
    else
        fmt::print(out_, "{}\n", line);
    std::fflush(out_);
    quarter_told_ = quarter;
    ended_ = done;
}

LoadProgress stderrLoadProgress() {
    auto line = std::make_shared<LoadProgressLine>(stderr, isatty(fileno(stderr)) != 0);
    return [line](const LoadStatus& status) { (*line)(status); };
}

}  // namespace tinviz
