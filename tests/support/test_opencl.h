#pragma once
// The OpenCL device the tests use: TINVIZ_TEST_DEVICE (as --device takes it), printed once.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "host/error.h"
#include "host/opencl/devices.h"

namespace tinviz::test {

inline std::string testDevice() {
    const char* env = std::getenv("TINVIZ_TEST_DEVICE");
    return env ? env : "";
}

// Why OpenCL tests cannot run here, or "" when a device is usable.
inline std::string openClUnavailable() {
    static const std::string reason = [] {
        try {
            const DeviceInfo d = selectDevice(testDevice());
            std::printf("[ opencl   ] device %d: %s (%s, %s)\n", d.index, d.name.c_str(), d.platform.c_str(),
                        d.version.c_str());
            return std::string();
        } catch (const Error& e) {
            return std::string(e.what());
        }
    }();
    return reason;
}

}  // namespace tinviz::test
