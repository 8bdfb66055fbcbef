#include "host/io/readers/stack_builder.h"

#include <unistd.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"

namespace tinviz::readers {
namespace {

// 0 when the system does not say.
double physicalMemoryBytes() {
    const long pages = sysconf(_SC_PHYS_PAGES), page_size = sysconf(_SC_PAGE_SIZE);
    return pages > 0 && page_size > 0 ? double(pages) * double(page_size) : 0;
}

std::string formatBytes(double bytes) {
    if (bytes >= double(1u << 30)) return fmt::format("{:.2f} GiB", bytes / double(1u << 30));
    if (bytes >= double(1u << 20)) return fmt::format("{:.1f} MiB", bytes / double(1u << 20));
    return fmt::format("{} bytes", bytes);
}

std::string formatSize(std::uint64_t x, std::uint64_t y, std::uint64_t z) {
    return fmt::format("{}x{}x{}", x, y, z);
}

// A spacing far outside any microscope's makes rays take billions of samples or none:
// refused, naming where it came from.
std::array<double, 3> checkedSpacing(const std::array<double, 3>& spacing, const std::string& source) {
    for (std::size_t axis = 0; axis < 3; ++axis)
        if (!(spacing[axis] >= kMinSpacingUm && spacing[axis] <= kMaxSpacingUm))
            throw Error(fmt::format("{}: voxel spacing {:g} µm along {} is outside [{:g}, {:g}] µm{}", source,
                                    spacing[axis], "xyz"[axis], kMinSpacingUm, kMaxSpacingUm,
                                    source == "--spacing" ? "" : " (give --spacing X,Y,Z to override it)"));
    return spacing;
}

}  // namespace

void StackBuilder::admit(const std::string& path, std::uint64_t nx, std::uint64_t ny, std::uint64_t nz,
                         std::uint64_t channels, FileSamples samples) {
    const SampleType type = storedType(samples);
    const std::string size = formatSize(nx, ny, nz);
    const std::string channel_count = fmt::format("{} channel{}", channels, channels == 1 ? "" : "s");
    if (nx == 0 || ny == 0 || nz == 0 || channels == 0)
        throw Error(fmt::format("{}: zero-sized volume ({} voxels, {})", path, size, channel_count));
    if (nx > kMaxAxis || ny > kMaxAxis || nz > kMaxAxis || channels > kMaxAxis)
        throw Error(fmt::format("{}: absurd dimensions {} voxels x {}; tinviz takes at most "
                                "{} along each axis",
                                path, size, channel_count, kMaxAxis));
    if (nx < 2 || ny < 2 || nz < 2)
        throw Error(fmt::format("{}: {} voxels is too thin: tinviz needs at least 2 voxels "
                                "along x, y and z, since trilinear cells span two sections",
                                path, size));
    if (!result_.inputs.empty()) {
        const Volume& volume = result_.volume;
        const std::string& first = result_.inputs.front().path;
        const std::array<std::uint64_t, 3> first_size{std::uint64_t(volume.size[0]), std::uint64_t(volume.size[1]),
                                                      std::uint64_t(volume.size[2])};
        if (std::array<std::uint64_t, 3>{nx, ny, nz} != first_size)
            throw Error(fmt::format("{}: channel sizes differ: {} voxels here but {} in {}; all "
                                    "channels must have the same size",
                                    path, size, formatSize(first_size[0], first_size[1], first_size[2]), first));
        if (type != volume.sample_type)
            throw Error(fmt::format("{}: sample types differ: {} here but {} in {}; all "
                                    "channels must share one sample type",
                                    path, describeKept(samples), describeKept(first_samples_), first));
    }
    const double bytes = double(nx) * double(ny) * double(nz) * double(channels) * double(sizeof(std::uint16_t));
    // The samples are held once as loaded and again bricked for a renderer: half of the
    // machine's memory is the most a volume may take, whatever the configured limit.
    const double machine = physicalMemoryBytes();
    const bool machine_bound = machine > 0 && machine / 2 < double(options_.max_bytes);
    const double limit = machine_bound ? machine / 2 : double(options_.max_bytes);
    if (double(bytes_) + bytes > limit)
        throw Error(fmt::format("{}: too large: {} voxels x {} need {}{}, more than the {} "
                                "limit{}",
                                path, size, channel_count, formatBytes(bytes),
                                bytes_ ? " on top of the inputs before it" : "", formatBytes(limit),
                                machine_bound ? fmt::format(" (half of this machine's {} of memory)",
                                                            formatBytes(machine))
                                              : std::string()));
    bytes_ += std::size_t(bytes);
    if (result_.inputs.empty()) first_samples_ = samples;
    result_.volume.size = {int(nx), int(ny), int(nz)};
    result_.volume.sample_type = type;
}

std::size_t StackBuilder::addChannels(const std::string& stem, std::size_t count) {
    const std::size_t first = result_.volume.channels.size();
    for (std::size_t c = 0; c < count; ++c) {
        Channel channel;
        channel.name = count == 1 ? stem : fmt::format("{}:c{}", stem, c);
        channel.voxels.assign(result_.volume.voxelCount(), 0);
        result_.volume.channels.push_back(std::move(channel));
    }
    return first;
}

std::uint16_t* StackBuilder::section(std::size_t channel, std::size_t z) {
    const std::size_t plane = std::size_t(result_.volume.size[0]) * std::size_t(result_.volume.size[1]);
    return result_.volume.channels[channel].voxels.data() + z * plane;
}

void StackBuilder::setSource(std::size_t channel, SourceRange source) {
    result_.volume.channels[channel].source = std::move(source);
}

void StackBuilder::setName(std::size_t channel, std::string name) {
    result_.volume.channels[channel].name = std::move(name);
}

const std::string& StackBuilder::channelName(std::size_t channel) const { return result_.volume.channels[channel].name; }

void StackBuilder::record(const std::string& path, std::string format, std::size_t channels,
                          const FileSpacing& spacing, std::vector<StoredLevel> levels,
                          std::shared_ptr<const StoredLevelReader> level_reader) {
    result_.inputs.push_back(
        {path, std::move(format), int(channels), spacing.complete(), std::move(levels), std::move(level_reader)});
    spacings_.push_back(spacing);
}

LoadedStacks StackBuilder::finish() {
    if (result_.inputs.empty()) throw Error("no input stacks given");
    result_.volume.spacing_um = resolveSpacing();
    return std::move(result_);
}

std::array<double, 3> StackBuilder::resolveSpacing() const {
    if (options_.spacing_um) {
        const auto& s = *options_.spacing_um;
        if (!usable(s[0]) || !usable(s[1]) || !usable(s[2]))
            throw Error(fmt::format("--spacing {},{},{}: spacing must be positive", s[0], s[1], s[2]));
        return checkedSpacing(s, "--spacing");
    }
    const auto& inputs = result_.inputs;
    const auto chosen =
        std::find_if(spacings_.begin(), spacings_.end(), [](const FileSpacing& s) { return s.complete(); });
    if (chosen != spacings_.end()) {
        const std::array<double, 3> spacing{*chosen->um[0], *chosen->um[1], *chosen->um[2]};
        const std::string& source = inputs[std::size_t(chosen - spacings_.begin())].path;
        for (std::size_t i = 0; i < spacings_.size(); ++i) {
            if (!spacings_[i].complete()) continue;
            for (std::size_t axis = 0; axis < 3; ++axis) {
                if (std::abs(*spacings_[i].um[axis] - spacing[axis]) > 1e-3 * spacing[axis]) {
                    spdlog::warn("{}: voxel spacing {}x{}x{} µm differs from {}x{}x{} µm in "
                                 "{}; using the latter (--spacing overrides)",
                                 inputs[i].path, *spacings_[i].um[0], *spacings_[i].um[1], *spacings_[i].um[2],
                                 spacing[0], spacing[1], spacing[2], source);
                    break;
                }
            }
        }
        return checkedSpacing(spacing, source);
    }
    // No input knows all three: fill in from the first that knows x (and y).
    for (std::size_t i = 0; i < spacings_.size(); ++i) {
        const FileSpacing& s = spacings_[i];
        if (!s.um[0]) continue;
        const std::array<double, 3> spacing{*s.um[0], s.um[1].value_or(*s.um[0]), s.um[2].value_or(*s.um[0])};
        spdlog::warn("{}: the z spacing is unknown; assuming {} µm, as along x (use --spacing "
                     "X,Y,Z to set it)",
                     inputs[i].path, spacing[2]);
        return checkedSpacing(spacing, inputs[i].path);
    }
    spdlog::warn("{}: the voxel spacing is unknown (no calibration in the file); assuming "
                 "1x1x1 µm (use --spacing X,Y,Z to set it)",
                 inputs.front().path);
    return {1, 1, 1};
}

}  // namespace tinviz::readers
