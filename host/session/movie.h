#pragma once
// A movie of an animation's frames: what `tinviz animate --movie` and the Python module's
// animate(movie=...) write once every frame of the path is on disk. NAME.mp4 is encoded by
// ffmpeg (spawned with an argument vector, never a shell: the name is the user's), NAME.gif
// by the OpenImageIO module; the movie is written under a temporary name and renamed, so it
// appears whole or not at all.
#include <string>

#include "host/session/animation.h"

namespace tinviz {

// The frame rates a movie may have, frames per second.
inline constexpr double kMinMovieFps = 1, kMaxMovieFps = 240;

// What writing `movie` needs, checked before any frame is rendered or folder created: a name
// ending .mp4 or .gif, a folder that exists and is writable, nothing but a file of that name,
// ffmpeg on PATH for .mp4, and `fps` within [kMinMovieFps, kMaxMovieFps]. Errors are one line
// starting with the movie's path (or "fps").
void checkMovie(const std::string& movie, double fps);

// Encodes frames 0 .. frame_count−1 of `frames` (the combined frames, or the mosaics, of
// out_dir/frame-NNNNN.png or out_dir/<view>/frame-NNNNN.png) into `movie` at `fps`. Every frame
// must exist: a split run writes its movie once the last part is done.
void writeMovie(const std::string& movie, const AnimationOutput& frames, int frame_count, double fps);

}  // namespace tinviz
