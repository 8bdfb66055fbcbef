#pragma once
// The one error type tinviz throws for bad input and failed I/O. Its message is a single line
// that names the file (or scene field) and what is wrong; the CLI prints it and exits non-zero.
#include <stdexcept>
#include <string>

namespace tinviz {

class Error : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

}  // namespace tinviz
