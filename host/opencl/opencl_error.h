#pragma once
// One helper turns an OpenCL failure into a readable tinviz::Error: the failing call and the
// error by name ("clEnqueueNDRangeKernel: CL_OUT_OF_RESOURCES (-5)").
#include <string>

#include <CL/opencl.hpp>

namespace tinviz {

const char* clErrorName(cl_int code);

// "what: call: CL_NAME (code)"
std::string describeClError(const cl::Error& e, const std::string& what);

}  // namespace tinviz
