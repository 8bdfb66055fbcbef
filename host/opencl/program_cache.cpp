#include "host/opencl/program_cache.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <unistd.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "host/error.h"
#include "host/opencl/opencl_error.h"

namespace tinviz {

const std::map<std::string, std::string>& embeddedKernelFiles();  // generated at build time

namespace fs = std::filesystem;

namespace {

constexpr const char* kSharedHeader = "tinviz_shared.h";
constexpr const char* kCacheMagic = "tinviz-program-cache-v1\n";

std::string readKernelFile(const std::string& name) {
    if (const char* dir = std::getenv("TINVIZ_KERNEL_DIR"); dir && *dir) {
        const fs::path path = fs::path(dir) / name;
        std::ifstream in(path, std::ios::binary);
        if (!in) throw Error(path.string() + ": cannot read kernel file (TINVIZ_KERNEL_DIR is set)");
        std::stringstream text;
        text << in.rdbuf();
        return text.str();
    }
    const auto& files = embeddedKernelFiles();
    const auto it = files.find(name);
    if (it == files.end()) throw Error("kernel file " + name + " is not embedded in this build");
    return it->second;
}

// FNV-1a, 64 bits: stable across runs and platforms, which std::hash is not.
std::uint64_t fnv1a(const std::string& text) {
    std::uint64_t h = 0xcbf29ce484222325ull;
    for (unsigned char c : text) h = (h ^ c) * 0x100000001b3ull;
    return h;
}

std::optional<fs::path> cacheDir() {
    if (const char* env = std::getenv("TINVIZ_KERNEL_CACHE"); env && *env) {
        const std::string v = env;
        if (v == "off" || v == "0") return std::nullopt;
        return fs::path(v);
    }
    if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg) return fs::path(xdg) / "tinviz/kernels";
    if (const char* home = std::getenv("HOME"); home && *home) return fs::path(home) / ".cache/tinviz/kernels";
    return std::nullopt;
}

double msSince(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

std::string buildLog(const cl::Program& program, const cl::Device& device) {
    try {
        return program.getBuildInfo<CL_PROGRAM_BUILD_LOG>(device);
    } catch (const cl::Error&) {
        return "(no build log available)";
    }
}

// Reads a cache entry; returns the binary when its recorded key matches.
std::optional<std::vector<unsigned char>> readEntry(const fs::path& path, const std::string& key) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return std::nullopt;
    std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::string header = kCacheMagic + key + '\0';
    if (data.size() <= header.size() || data.compare(0, header.size(), header) != 0) return std::vector<unsigned char>{};
    return std::vector<unsigned char>(data.begin() + std::ptrdiff_t(header.size()), data.end());
}

void writeEntry(const fs::path& path, const std::string& key, const std::vector<unsigned char>& binary) {
    std::error_code ec;
    fs::create_directories(path.parent_path(), ec);
    const fs::path tmp = path.string() + fmt::format(".tmp-{}", getpid());
    {
        std::ofstream out(tmp, std::ios::binary);
        out << kCacheMagic << key << '\0';
        out.write(reinterpret_cast<const char*>(binary.data()), std::streamsize(binary.size()));
        if (!out) {
            spdlog::debug("cannot write program cache entry {}", tmp.string());
            fs::remove(tmp, ec);
            return;
        }
    }
    fs::rename(tmp, path, ec);  // a cache is an optimisation: failing to fill it is not an error
    if (ec) fs::remove(tmp, ec);
}

}  // namespace

std::string kernelSource(const std::string& file_name) {
    std::string source = readKernelFile(file_name);
    const std::string directive = std::string("#include \"") + kSharedHeader + "\"";
    const auto at = source.find(directive);
    if (at != std::string::npos) {
        // #line keeps build-log line numbers pointing into the right file.
        const auto line_after = 2 + std::count(source.begin(), source.begin() + std::ptrdiff_t(at), '\n');
        source.replace(at, directive.size(),
                       fmt::format("#line 1 \"{}\"\n{}\n#line {} \"{}\"", kSharedHeader,
                                   readKernelFile(kSharedHeader), line_after, file_name));
    }
    return source;
}

BuiltProgram buildProgram(const cl::Context& context, const DeviceInfo& device, const std::string& file_name,
                          const std::string& options) {
    const auto start = std::chrono::steady_clock::now();
    const std::string source = kernelSource(file_name);
    // Everything that could change the binary is in the key, and stored in the entry too,
    // so a hash collision cannot load the wrong program.
    const std::string key = fmt::format("{}\n{}\n{} {}\n{}\n{}\n{}\n", fnv1a(source), options, device.platform,
                                        device.platform_version, device.name, device.version, device.driver_version);
    const auto dir = cacheDir();
    const fs::path entry = dir ? *dir / fmt::format("{:016x}.bin", fnv1a(key + source)) : fs::path();

    if (dir) {
        if (auto binary = readEntry(entry, key)) {
            try {
                if (binary->empty()) throw Error("header mismatch");
                cl::Program program(context, {device.device}, cl::Program::Binaries(1, *binary));
                program.build({device.device}, options.c_str());
                return {program, msSince(start), true, {}};
            } catch (const std::exception&) {
                spdlog::warn("program cache entry {} is corrupt or unusable; rebuilding it", entry.string());
            }
        }
    }

    cl::Program program(context, source);
    try {
        program.build({device.device}, options.c_str());
    } catch (const cl::Error& e) {
        throw Error(fmt::format("kernel {} failed to build on {} with options \"{}\": {}\nbuild log:\n{}", file_name,
                                device.name, options, clErrorName(e.err()), buildLog(program, device.device)));
    }
    // The kernels build without warnings (tested); one that appears is said, not swallowed.
    std::string warnings = buildLog(program, device.device);
    if (warnings.find("warning") == std::string::npos)
        warnings.clear();
    else
        spdlog::warn("kernel {} built on {} with options \"{}\" with warnings:\n{}", file_name, device.name, options,
                     warnings);
    if (dir) {
        const auto binaries = program.getInfo<CL_PROGRAM_BINARIES>();
        if (!binaries.empty() && !binaries.front().empty()) writeEntry(entry, key, binaries.front());
    }
    return {program, msSince(start), false, warnings};
}

}  // namespace tinviz
