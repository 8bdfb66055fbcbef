#pragma once
// OpenCL platform and device discovery, and the choice of one device.
#include <cstdint>
#include <string>
#include <vector>

#include <CL/opencl.hpp>

namespace tinviz {

struct DeviceInfo {
    int index = 0;  // position in listDevices(), what `--device N` names
    std::string platform, platform_version;
    std::string name, vendor, type, version, driver_version;
    unsigned compute_units = 0;
    std::uint64_t global_memory = 0, max_allocation = 0;
    std::uint64_t global_memory_cache = 0;  // bytes (PoCL: the CPU's last-level cache)
    bool image_support = false;
    cl::Device device;
};

// Every device of every platform. Throws tinviz::Error, naming the package to install and
// the reference backend, when there is no OpenCL platform or device at all.
std::vector<DeviceInfo> listDevices();

// `spec`: "" (the first GPU, else the first CPU device), an index N, "cpu", "gpu", or a
// case-insensitive substring of the device or platform name. An unknown spec is an error
// that lists the valid devices.
DeviceInfo selectDevice(const std::string& spec);

}  // namespace tinviz
