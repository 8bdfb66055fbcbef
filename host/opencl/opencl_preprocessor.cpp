// The OpenCL implementation of the pre-processing steps (host/preprocess/preprocess.h): one context,
// queue and program per instance, the channel kept on the device across the steps of a
// pipeline. The kernels are in kernels/preprocess.cl; what they compute is defined in
// host/preprocess/preprocess.cpp and docs/preprocessing.md.
#include <cstdlib>
#include <limits>
#include <utility>

#include <CL/opencl.hpp>
#include <fmt/format.h>

#include "host/error.h"
#include "host/opencl/devices.h"
#include "host/opencl/opencl_error.h"
#include "host/opencl/program_cache.h"
#include "host/preprocess/preprocess.h"

namespace tinviz {

namespace {

std::string mib(std::uint64_t bytes) { return fmt::format("{:.1f} MiB", double(bytes) / (1 << 20)); }

}  // namespace

struct OpenClPreprocessor::State {
    DeviceInfo device;
    cl::Context context;
    cl::CommandQueue queue;
    BuiltProgram program;
    cl::Kernel median, histogram, stretch, apply_table, threshold;
};

OpenClPreprocessor::OpenClPreprocessor(const std::string& device) : state_(std::make_unique<State>()) {
    State& s = *state_;
    s.device = selectDevice(device);
    try {
        s.context = cl::Context(s.device.device);
        s.queue = cl::CommandQueue(s.context, s.device.device);
        std::string options = "-cl-std=CL1.2";
        // The same developers' switch as the renderer's: extra -D flags for experiments.
        if (const char* extra = std::getenv("TINVIZ_KERNEL_OPTIONS"); extra && *extra)
            options = fmt::format("{} {}", options, extra);
        s.program = buildProgram(s.context, s.device, "preprocess.cl", options);
        s.median = cl::Kernel(s.program.program, "tz_median");
        s.histogram = cl::Kernel(s.program.program, "tz_histogram");
        s.stretch = cl::Kernel(s.program.program, "tz_stretch");
        s.apply_table = cl::Kernel(s.program.program, "tz_apply_table");
        s.threshold = cl::Kernel(s.program.program, "tz_threshold");
    } catch (const cl::Error& e) {
        throw Error(describeClError(e, "setting up OpenCL pre-processing on " + s.device.name));
    }
}

OpenClPreprocessor::~OpenClPreprocessor() = default;

void OpenClPreprocessor::apply(Volume& volume, int channel, const Pipeline& pipeline) {
    checkPipeline(volume, channel, pipeline);
    if (pipeline.empty() || volume.voxelCount() == 0) return;
    State& s = *state_;
    std::vector<std::uint16_t>& voxels = volume.channels[std::size_t(channel)].voxels;
    const std::size_t count = voxels.size();
    const std::uint64_t bytes = count * sizeof(std::uint16_t);
    // The kernels index with 32-bit counts and count histograms in 32-bit bins.
    if (count > std::numeric_limits<std::uint32_t>::max())
        throw Error(fmt::format("OpenCL pre-processing handles at most 2^32 voxels per channel, not {} "
                                "(use --backend reference)",
                                count));
    if (bytes > s.device.max_allocation)
        throw Error(fmt::format("pre-processing a channel needs {} per buffer, but {} allows at most {} "
                                "(use --backend reference, or crop the volume)",
                                mib(bytes), s.device.name, mib(s.device.max_allocation)));
    const std::uint32_t max_value = sampleTypeMax(volume.sample_type);
    const std::size_t bin_count = std::size_t(max_value) + 1;
    const cl_uint n = cl_uint(count);
    const cl::NDRange voxel_range(count);

    try {
        // The channel stays on the device from the first step to the last; only histograms
        // (at most 256 KiB) come back between steps.
        cl::Buffer data(s.context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, bytes, voxels.data());
        cl::Buffer scratch, bins, table;

        auto deviceHistogram = [&] {
            if (bins() == nullptr) bins = cl::Buffer(s.context, CL_MEM_READ_WRITE, bin_count * sizeof(cl_uint));
            s.queue.enqueueFillBuffer(bins, cl_uint(0), 0, bin_count * sizeof(cl_uint));
            s.histogram.setArg(0, data);
            s.histogram.setArg(1, bins);
            s.histogram.setArg(2, n);
            s.queue.enqueueNDRangeKernel(s.histogram, cl::NullRange, voxel_range);
            std::vector<cl_uint> counts(bin_count);
            s.queue.enqueueReadBuffer(bins, CL_TRUE, 0, bin_count * sizeof(cl_uint), counts.data());
            return std::vector<std::uint64_t>(counts.begin(), counts.end());
        };

        for (const auto& step : pipeline) {
            if (const auto* m = std::get_if<MedianStep>(&step)) {
                if (scratch() == nullptr) scratch = cl::Buffer(s.context, CL_MEM_READ_WRITE, bytes);
                const int r = m->k / 2;
                s.median.setArg(0, data);
                s.median.setArg(1, scratch);
                s.median.setArg(2, cl_int(volume.size[0]));
                s.median.setArg(3, cl_int(volume.size[1]));
                s.median.setArg(4, cl_int(volume.size[2]));
                s.median.setArg(5, cl_int(r));
                s.median.setArg(6, cl_int(m->three_d ? r : 0));
                s.queue.enqueueNDRangeKernel(
                    s.median, cl::NullRange,
                    cl::NDRange(std::size_t(volume.size[0]), std::size_t(volume.size[1]), std::size_t(volume.size[2])));
                std::swap(data, scratch);
            } else if (const auto* st = std::get_if<StretchStep>(&step)) {
                const StretchBounds b = stretchBounds(deviceHistogram(), *st);
                if (b.hi <= b.lo) continue;
                s.stretch.setArg(0, data);
                s.stretch.setArg(1, n);
                s.stretch.setArg(2, cl_uint(b.lo));
                s.stretch.setArg(3, cl_uint(b.hi));
                s.stretch.setArg(4, cl_uint(max_value));
                s.queue.enqueueNDRangeKernel(s.stretch, cl::NullRange, voxel_range);
            } else if (std::holds_alternative<EqualizeStep>(step)) {
                const auto mapping = equalizationTable(deviceHistogram(), max_value);
                if (mapping.empty()) continue;
                // A fresh buffer each time: the previous table may still be in use by a queued kernel.
                table = cl::Buffer(s.context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                   mapping.size() * sizeof(std::uint16_t), const_cast<std::uint16_t*>(mapping.data()));
                s.apply_table.setArg(0, data);
                s.apply_table.setArg(1, n);
                s.apply_table.setArg(2, table);
                s.queue.enqueueNDRangeKernel(s.apply_table, cl::NullRange, voxel_range);
            } else if (const auto* t = std::get_if<ThresholdStep>(&step)) {
                s.threshold.setArg(0, data);
                s.threshold.setArg(1, n);
                s.threshold.setArg(2, cl_uint(t->level));
                s.queue.enqueueNDRangeKernel(s.threshold, cl::NullRange, voxel_range);
            }
        }
        s.queue.enqueueReadBuffer(data, CL_TRUE, 0, bytes, voxels.data());
    } catch (const cl::Error& e) {
        throw Error(describeClError(e, "pre-processing on " + s.device.name));
    }
}

}  // namespace tinviz
