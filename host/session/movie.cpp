#include "host/session/movie.h"

#include <filesystem>
#include <unistd.h>
#include <vector>

#include <fmt/format.h>

#include "host/error.h"
#include "host/io/image_io.h"
#include "host/io/png_io.h"
#include "host/oiio/oiio_module.h"
#include "host/session/run_program.h"

namespace tinviz {

namespace {

namespace fs = std::filesystem;

bool isGif(const std::string& movie) { return fs::path(movie).extension() == ".gif"; }

std::string ffmpegMissing(const std::string& movie) {
    return movie + ": ffmpeg is not installed (apt-get install ffmpeg), so only a NAME.gif movie "
                   "(an animated GIF) can be written";
}

}  // namespace

void checkMovie(const std::string& movie, double fps) {
    // Found only after every frame had been written, these cost a whole render (issue 10 §4).
    const fs::path path(movie);
    const std::string extension = path.extension().string();
    if (extension != ".mp4" && extension != ".gif")
        throw Error(fmt::format("{}: a movie is NAME.mp4 (encoded by ffmpeg) or NAME.gif, not {}", movie,
                                extension.empty() ? "a name without an extension" : extension));
    const fs::path folder = path.parent_path();
    if (!folder.empty() && !fs::is_directory(folder))
        throw Error(fmt::format("{}: the movie's folder {} does not exist", movie, folder.string()));
    if (access(folder.empty() ? "." : folder.c_str(), W_OK) != 0)
        throw Error(fmt::format("{}: the movie's folder {} is not writable", movie,
                                folder.empty() ? "(the current folder)" : folder.string()));
    if (fs::is_directory(path)) throw Error(fmt::format("{}: is a folder, not a movie file", movie));
    if (!(fps >= kMinMovieFps && fps <= kMaxMovieFps))
        throw Error(fmt::format("fps {:g}: a movie plays at {:g} to {:g} frames per second", fps, kMinMovieFps,
                                kMaxMovieFps));
    if (!isGif(movie) && !programOnPath("ffmpeg")) throw Error(ffmpegMissing(movie));
}

void writeMovie(const std::string& movie, const AnimationOutput& frames, int frame_count, double fps) {
    checkMovie(movie, fps);  // again: the frames took a while, and the folder or PATH may have changed
    const fs::path target(movie);
    // Of the views, a movie shows the first: the combined frames, or the mosaics.
    const fs::path folder = fs::path(animationFrameFiles(frames, 0, 0).front().second).parent_path();
    const auto frameFile = [&](int n) { return (folder / fmt::format("frame-{:05d}.png", n)).string(); };
    for (int n = 0; n < frame_count; ++n)
        if (!fs::exists(frameFile(n)))
            throw Error(fmt::format("{}: frame {} is missing; a movie needs every frame (render them all first)", movie,
                                    n));
    removeStaleTemporaries(target.parent_path().string());
    // The temporary keeps the extension: ffmpeg picks the container by it.
    const fs::path tmp = temporaryPathFor(movie) + target.extension().string();
    if (isGif(movie)) {
        // The frames read back by libpng, written by the OpenImageIO module.
        std::vector<Rgb8Frame> images;
        for (int n = 0; n < frame_count; ++n) {
            const PngPixels png = readPng(frameFile(n));
            if (png.channels != 3 || png.bit_depth != 8)
                throw Error(fmt::format("{}: frame {} is not an 8-bit RGB PNG", movie, n));
            images.push_back({png.width, png.height, std::vector<unsigned char>(png.samples.begin(), png.samples.end())});
        }
        try {
            oiioModule().writeGif(tmp.string(), images, int(fps));
        } catch (...) {
            std::error_code ignored;
            fs::remove(tmp, ignored);
            throw;
        }
    } else {
        // An argument vector, never a shell command line: the paths are the user's.
        const int status = runProgram({"ffmpeg", "-loglevel", "error", "-y", "-framerate", fmt::format("{}", fps), "-i",
                                       (folder / "frame-%05d.png").string(), "-c:v", "libx264", "-pix_fmt", "yuv420p",
                                       "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", tmp.string()});
        if (status != 0) {
            std::error_code ignored;
            fs::remove(tmp, ignored);
            throw Error(movie + ": ffmpeg failed to encode the frames");
        }
    }
    fs::rename(tmp, target);
}

}  // namespace tinviz
