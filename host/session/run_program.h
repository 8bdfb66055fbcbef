#pragma once
// Running another program (ffmpeg) without a shell: the arguments travel as a vector, so no
// path or name a user gives is ever parsed as shell syntax.
#include <string>
#include <vector>

namespace tinviz {

// Whether `name` is an executable file in one of PATH's folders.
bool programOnPath(const std::string& name);

// Runs argv[0] (searched in PATH) with `argv`, stdin from /dev/null, and waits. Returns its
// exit status, or -1 if it could not be started or did not exit normally.
int runProgram(const std::vector<std::string>& argv);

}  // namespace tinviz
