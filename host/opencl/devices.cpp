#include "host/opencl/devices.h"

#include <algorithm>
#include <cctype>

#include <fmt/format.h>

#include "host/error.h"
#include "host/opencl/opencl_error.h"

namespace tinviz {

namespace {

constexpr const char* kNoOpenCl =
    "no OpenCL platform found: install PoCL (apt-get install pocl-opencl-icd) for the CPU, "
    "or a GPU driver's ICD, or use --backend reference";

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return s;
}

std::string typeName(cl_device_type type) {
    if (type & CL_DEVICE_TYPE_GPU) return "GPU";
    if (type & CL_DEVICE_TYPE_CPU) return "CPU";
    if (type & CL_DEVICE_TYPE_ACCELERATOR) return "accelerator";
    return "other";
}

std::string validList(const std::vector<DeviceInfo>& devices) {
    std::string list;
    for (const auto& d : devices)
        list += fmt::format("{}{} = {} {} ({})", list.empty() ? "" : "; ", d.index, d.type, d.name, d.platform);
    return list;
}

}  // namespace

std::vector<DeviceInfo> listDevices() {
    std::vector<cl::Platform> platforms;
    try {
        cl::Platform::get(&platforms);
    } catch (const cl::Error&) {
        throw Error(kNoOpenCl);  // the ICD loader reports "no platform" as an error
    }
    std::vector<DeviceInfo> devices;
    for (const auto& platform : platforms) {
        std::vector<cl::Device> found;
        try {
            platform.getDevices(CL_DEVICE_TYPE_ALL, &found);
        } catch (const cl::Error& e) {
            if (e.err() == CL_DEVICE_NOT_FOUND) continue;
            throw Error(describeClError(e, "listing OpenCL devices"));
        }
        for (auto& device : found) {
            DeviceInfo d;
            d.index = int(devices.size());
            d.platform = platform.getInfo<CL_PLATFORM_NAME>();
            d.platform_version = platform.getInfo<CL_PLATFORM_VERSION>();
            d.name = device.getInfo<CL_DEVICE_NAME>();
            d.vendor = device.getInfo<CL_DEVICE_VENDOR>();
            d.type = typeName(device.getInfo<CL_DEVICE_TYPE>());
            d.version = device.getInfo<CL_DEVICE_VERSION>();
            d.driver_version = device.getInfo<CL_DRIVER_VERSION>();
            d.compute_units = device.getInfo<CL_DEVICE_MAX_COMPUTE_UNITS>();
            d.global_memory = device.getInfo<CL_DEVICE_GLOBAL_MEM_SIZE>();
            d.max_allocation = device.getInfo<CL_DEVICE_MAX_MEM_ALLOC_SIZE>();
            d.global_memory_cache = device.getInfo<CL_DEVICE_GLOBAL_MEM_CACHE_SIZE>();
            d.image_support = device.getInfo<CL_DEVICE_IMAGE_SUPPORT>() != CL_FALSE;
            d.device = device;
            devices.push_back(std::move(d));
        }
    }
    if (devices.empty()) throw Error(kNoOpenCl);
    return devices;
}

DeviceInfo selectDevice(const std::string& spec) {
    const auto devices = listDevices();
    const auto firstOfType = [&](const char* type) -> const DeviceInfo* {
        for (const auto& d : devices)
            if (d.type == type) return &d;
        return nullptr;
    };
    if (spec.empty()) {
        if (const auto* gpu = firstOfType("GPU")) return *gpu;
        if (const auto* cpu = firstOfType("CPU")) return *cpu;
        return devices.front();
    }
    const std::string s = lower(spec);
    if (s == "cpu" || s == "gpu") {
        if (const auto* d = firstOfType(s == "cpu" ? "CPU" : "GPU")) return *d;
        throw Error(fmt::format("--device {}: no {} device; valid devices: {}", spec, s, validList(devices)));
    }
    if (std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); })) {
        const std::size_t n = std::stoul(s);
        if (n < devices.size()) return devices[n];
        throw Error(fmt::format("--device {}: no device with that index; valid devices: {}", spec, validList(devices)));
    }
    for (const auto& d : devices)
        if (lower(d.name).find(s) != std::string::npos || lower(d.platform).find(s) != std::string::npos) return d;
    throw Error(fmt::format("--device {}: no device matches; valid devices: {}", spec, validList(devices)));
}

}  // namespace tinviz
