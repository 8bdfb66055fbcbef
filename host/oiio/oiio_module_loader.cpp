// Finds and loads libtinviz_oiio.so on the first call of oiioModule() (host/oiio/oiio_module.h).
#include <dlfcn.h>

#include <filesystem>
#include <mutex>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "host/error.h"
#include "host/oiio/oiio_module.h"

namespace tinviz {

namespace {

namespace fs = std::filesystem;

// Where the module may be, in order. The build puts it beside build/tinviz; `cmake --install`
// puts the executable in <prefix>/bin and the module in <prefix>/lib/tinviz (TINVIZ_MODULE_DIR,
// relative to the executable's folder, from CMake).
std::vector<fs::path> candidates() {
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (ec) return {};
    const fs::path dir = exe.parent_path();
    return {dir / kOiioModuleFileName, (dir / TINVIZ_MODULE_DIR / kOiioModuleFileName).lexically_normal()};
}

const OiioModule* load() {
    std::vector<fs::path> paths;
    const char* override_path = std::getenv(kOiioModuleEnvVar);
    if (override_path && *override_path) paths.push_back(override_path);
    else paths = candidates();

    std::string tried;
    for (const fs::path& path : paths) {
        std::error_code ec;
        if (!fs::exists(path, ec)) {
            tried += fmt::format("{}{} (missing)", tried.empty() ? "" : ", ", path.string());
            continue;
        }
        // RTLD_LOCAL: OpenImageIO's symbols stay inside the module; RTLD_NOW: a broken closure
        // is reported here, once, rather than as a crash in the middle of a write.
        void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
        if (!handle) throw Error(fmt::format("cannot load the OpenImageIO module {}: {}", path.string(), dlerror()));
        auto factory = reinterpret_cast<OiioModuleFactory>(dlsym(handle, kOiioModuleFactoryName));
        if (!factory)
            throw Error(fmt::format("{} is not a tinviz OpenImageIO module (no {})", path.string(),
                                    kOiioModuleFactoryName));
        const OiioModule* module = factory(kOiioModuleInterfaceVersion);
        if (!module)
            throw Error(fmt::format("{} was built for another tinviz (interface version {} wanted); rebuild it",
                                    path.string(), kOiioModuleInterfaceVersion));
        // Never dlclose'd: the module lives as long as the process.
        return module;
    }
    throw Error(fmt::format("the OpenImageIO module {} is needed for this (EXR, reading non-PNG images, JPEG, GIF, "
                            "histogram plots, the overview) and was not found: looked at {}; set {} to its path",
                            kOiioModuleFileName, tried.empty() ? "nothing (/proc/self/exe unreadable)" : tried,
                            kOiioModuleEnvVar));
}

}  // namespace

const OiioModule& oiioModule() {
    // A failed load is retried on the next call rather than cached: the error is thrown to the
    // caller each time, and a viewer can go on serving PNGs meanwhile.
    static std::mutex mutex;
    static const OiioModule* module = nullptr;
    std::lock_guard lock(mutex);
    if (!module) module = load();
    return *module;
}

}  // namespace tinviz
