#include "host/session/volume_info.h"

#include <fmt/format.h>

namespace tinviz {

const std::vector<double>& infoPercentiles() {
    static const std::vector<double> percents{0.5, 1, 50, 99, 99.8};
    return percents;
}

nlohmann::ordered_json volumeInfoJson(const Volume& v, const std::vector<InputDescription>& inputs,
                                      const std::vector<std::vector<std::uint64_t>>* histograms) {
    nlohmann::ordered_json j;
    j["channels"] = v.channels.size();
    j["size"] = {v.size[0], v.size[1], v.size[2]};
    j["dtype"] = sampleTypeName(v.sample_type);
    j["spacing_um"] = {v.spacing_um[0], v.spacing_um[1], v.spacing_um[2]};
    for (const auto& in : inputs) {
        nlohmann::ordered_json input{{"path", in.path}, {"format", in.format}, {"channels", in.channel_count},
                                     {"spacing_from_file", in.spacing_from_file}};
        // The resolution levels a multiscale input stores (OME-Zarr), the loaded one first.
        for (const StoredLevel& level : in.levels)
            input["levels"].push_back({{"path", level.path},
                                       {"size", {level.size[0], level.size[1], level.size[2]}},
                                       {"spacing_um", {level.spacing_um[0], level.spacing_um[1], level.spacing_um[2]}},
                                       {"translation_um",
                                        {level.translation_um[0], level.translation_um[1], level.translation_um[2]}}});
        j["inputs"].push_back(std::move(input));
    }
    for (int c = 0; c < int(v.channels.size()); ++c) {
        const ChannelStats stats = histograms ? statsFromHistogram((*histograms)[std::size_t(c)], infoPercentiles())
                                              : channelStats(v, c, infoPercentiles());
        nlohmann::ordered_json s{{"name", v.channels[std::size_t(c)].name}, {"min", stats.min},
                                 {"max", stats.max}, {"mean", stats.mean}};
        for (const auto& [p, value] : stats.percentiles) s["percentiles"][fmt::format("{:g}", p)] = value;
        // A mapped channel (int16, float32 files) says what its stored 0..65535 stand for.
        if (const auto& source = v.channels[std::size_t(c)].source)
            s["mapped_from"] = {{"dtype", source->type}, {"min", source->min}, {"max", source->max}};
        j["stats"].push_back(s);
    }
    return j;
}

}  // namespace tinviz
