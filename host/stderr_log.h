#pragma once
// How every tinviz front end (the CLI, the Python module) reports: the library's messages on
// stderr as "tinviz: <level>: <message>", never on stdout where they would mix with output,
// and SPDLOG_LEVEL=debug adding the set-up phases and each frame's times. Header-only: callers
// link spdlog::spdlog, so the logger lands in the library's registry, not a copy of it.
#include <spdlog/cfg/env.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace tinviz {

inline void logToStderr() {
    if (!spdlog::get("tinviz")) {
        auto logger = spdlog::stderr_color_mt("tinviz");
        logger->set_pattern("tinviz: %l: %v");
        spdlog::set_default_logger(logger);
    }
    spdlog::cfg::load_env_levels();
}

}  // namespace tinviz
