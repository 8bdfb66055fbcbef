#pragma once
// The progress line a command prints while a load takes longer than a second:
//     loading big.tif: 45 % (135 of 300 planes)
// On a terminal the line is rewritten in place and ends when the input is loaded; into a file
// or a pipe (a log) it is written as separate lines, one per quarter, so logs stay short.
#include <chrono>
#include <cstdio>
#include <string>

#include "host/io/stack_loader.h"

namespace tinviz {

class LoadProgressLine {
public:
    // `quiet_for`: how long a load may run before anything is printed.
    LoadProgressLine(std::FILE* out, bool terminal, std::chrono::milliseconds quiet_for = std::chrono::seconds(1));

    void operator()(const LoadStatus& status);

private:
    std::FILE* out_;
    bool terminal_;
    std::chrono::milliseconds quiet_for_;
    std::string path_;                              // the input being loaded
    std::chrono::steady_clock::time_point started_;  // when its first status came
    int quarter_told_ = -1;                          // not on a terminal: the last quarter printed
    bool ended_ = false;                             // the input's last line was printed
};

// A progress callback printing such a line on stderr (a terminal or not, as it is).
LoadProgress stderrLoadProgress();

}  // namespace tinviz
