#pragma once
// Kernel sources and program builds.
//
// Sources are embedded in the binary at build time (kernels/*.cl and tinviz_shared.h); set
// TINVIZ_KERNEL_DIR to a kernels/ folder to load them from disk while developing. Built
// program binaries are cached on disk, keyed by the source, the build options, the platform,
// the device and the driver version: in $TINVIZ_KERNEL_CACHE if set ("off" disables the
// cache), else $XDG_CACHE_HOME/tinviz/kernels, else ~/.cache/tinviz/kernels. A corrupt or
// unusable entry is rebuilt with a warning.
#include <string>

#include <CL/opencl.hpp>

#include "host/opencl/devices.h"

namespace tinviz {

// The text of a kernel file with `#include "tinviz_shared.h"` replaced by the header itself,
// so that what is compiled (and hashed for the cache) is complete.
std::string kernelSource(const std::string& file_name);

struct BuiltProgram {
    cl::Program program;
    double build_ms = 0;     // wall time to get a usable program (compile, or cache load)
    bool from_cache = false;
    // A fresh build's log where the compiler warned (also logged as a warning), else empty.
    std::string warnings;
};

// Builds (or loads from the cache) `file_name` for one device. A failed build throws
// tinviz::Error carrying the kernel, the options and the whole build log.
BuiltProgram buildProgram(const cl::Context& context, const DeviceInfo& device,
                          const std::string& file_name, const std::string& options);

}  // namespace tinviz
