#pragma once
// Running the tinviz command line from tests: scratch folders, the command, its output.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <sys/wait.h>

namespace tinviz::test {

inline std::string readFile(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// An empty folder for one test: TINVIZ_TEST_TMP_DIR/<area>/<name>, emptied first.
inline std::filesystem::path scratchDir(const std::string& area, const std::string& name) {
    const auto dir = std::filesystem::path(TINVIZ_TEST_TMP_DIR) / area / name;
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

struct CliRun {
    int exit_code = -1;
    std::string out, err;
};

// Runs `tinviz ARGS`, keeping stdout and stderr in `dir`; `env` is prepended to the command
// line (e.g. "OCL_ICD_VENDORS=/nowhere").
inline CliRun runCli(const std::string& args, const std::filesystem::path& dir, const std::string& env = "") {
    const auto out = dir / "stdout.txt", err = dir / "stderr.txt";
    const std::string cmd =
        env + " " + std::string(TINVIZ_CLI_PATH) + " " + args + " >" + out.string() + " 2>" + err.string();
    CliRun r;
    const int status = std::system(cmd.c_str());
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = readFile(out);
    r.err = readFile(err);
    // A failed run's stderr goes into the test's own output, where a failed assertion on the exit
    // code would otherwise show only the code. scripts/lsan_tracer_crashes.py reads that output:
    // LeakSanitizer's tracer crash in the child (exit 1 under ASan) is then recognised and rerun,
    // and any other cause is there to read.
    if (r.exit_code != 0) std::cerr << "tinviz " << args << ": exit " << r.exit_code << ", stderr:\n" << r.err;
    return r;
}

}  // namespace tinviz::test
