// The loader is a dispatch: each input is an OME-Zarr store (a folder with zarr metadata), a
// folder or pattern of sections, or one TIFF file
// of whichever layout; the readers in host/io/readers/ check and read their format, all into
// one StackBuilder, which holds the checks that span inputs (sizes, sample types, memory) and
// decides the spacing.
#include "host/io/stack_loader.h"

#include <fmt/format.h>

#include <filesystem>

#include "host/error.h"
#include "host/io/readers/section_series.h"
#include "host/io/readers/stack_builder.h"
#include "host/io/readers/tiff_stack.h"
#include "host/io/readers/zarr_store.h"

namespace tinviz {

LoadedStacks loadStacks(const std::vector<std::string>& inputs, const LoadOptions& options) {
    namespace fs = std::filesystem;
    readers::StackBuilder builder(options);
    for (const std::string& input : inputs) {
        std::error_code error;
        const auto status = fs::status(input, error);
        if (fs::is_directory(status) && readers::isZarrStore(input))
            readers::readZarrStore(input, builder);
        else if (fs::is_directory(status))
            readers::readSectionSeries(input, /*is_folder=*/true, builder);
        else if (fs::exists(status))
            readers::readTiffStack(input, builder);
        else if (readers::hasGlobCharacters(input))
            readers::readSectionSeries(input, /*is_folder=*/false, builder);
        else
            throw Error(fmt::format("{}: no such file or folder", input));
    }
    return builder.finish();
}

}  // namespace tinviz
